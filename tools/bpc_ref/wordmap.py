"""Word map of a model's vocabulary from WordNet (offline; the C++ library only reads the result).

A user's text may use words the text encoder never saw ("a person strolls", "jogging"). This tool reads the
WordNet 3.0 database files (Debian package wordnet-base: /usr/share/wordnet) and maps every WordNet word that
is close to a vocabulary word to that word:

1. inflections of a vocabulary word's base form: "jog", "jogging", "jogged" -> "jogs" (WordNet's morphy:
   exception lists + suffix rules);
2. otherwise the nearest vocabulary word through WordNet relations from the word's senses: synonyms (the
   same synset), hypernyms, similar-to / also-see / verb groups, derivational links and pertainyms (adverb ->
   adjective), at most MAX_DISTANCE links (antonyms and hyponyms are never followed). Ties go to the word's
   more frequent sense, then to the target's more frequent sense, then alphabetically.

The target keeps the form of the input where the vocabulary has it ("jogging" -> "walking" would be -ing;
verbs otherwise take the vocabulary's third person, as the captions do: "strolled" -> "walks").

    PYTHONPATH=tools python3 -m bpc_ref.wordmap data/model            # writes data/model/word_map.json
    PYTHONPATH=tools python3 -m bpc_ref.wordmap data/model --explain jog stroll jumping
    PYTHONPATH=tools python3 -m bpc_ref.wordmap data/model --vocabulary-md docs/vocabulary.md

The map is deterministic for a given vocabulary and WordNet. The C++ loader (src/pipeline.cpp) reads
word_map.json when the model directory has one (format below) and refuses targets outside the vocabulary.
"""
import argparse
import heapq
import json
import os
import re
import sys

WORDNET_DIR = "/usr/share/wordnet"
MAX_DISTANCE = 2
FORMAT = "bpc-word-map"
FORMAT_VERSION = 1

POS = ("n", "v", "a", "r")
POS_FILE = {"n": "noun", "v": "verb", "a": "adj", "r": "adv"}
# Relations followed from a synset (WordNet pointer symbols) and their cost. A hypernym link is only taken
# from the word's own senses (after another link it leads to generic words: greet -> greeter -> person).
FOLLOW = {"@": 1, "@i": 1, "&": 1, "^": 1, "$": 1, "+": 1.5, "\\": 0.5, "=": 1}
HYPERNYMS = ("@", "@i")
# Cost of using the word's n-th most frequent sense (0-based): rank * SENSE_COST; the total is <= MAX_DISTANCE.
SENSE_COST = 0.5
# Function words and the like: never targets of a mapping (they carry no motion) and never mapped.
FUNCTION_WORDS = {"a", "an", "and", "the", "their", "to", "in", "for", "with", "without", "while", "like", "over",
                  "out", "up", "way", "very", "back", "forth"}
# Closed-class words that WordNet lists with open-class senses ("then": a point in time, "down": gloomy):
# never mapped (they stay unknown).
STOP_WORDS = {"then", "on", "off", "down", "at", "of", "by", "from", "into", "onto", "is", "are", "be", "it", "its",
              "his", "her", "he", "she", "they", "them", "this", "that", "there", "here", "so", "as", "after",
              "before", "again", "around", "about", "also", "just", "some", "one", "two", "three", "i", "we", "you",
              "who", "which", "what", "when", "until", "all", "any", "each", "other", "not", "no", "or", "but",
              "through", "toward", "towards", "across", "along", "near", "first", "next", "finally", "now", "still",
              "then", "than", "too", "much", "many", "more", "most", "less", "few", "own", "same", "such", "only",
              "am", "was", "were", "been", "being", "has", "have", "had", "do", "did", "will", "would", "can",
              "could", "should", "may", "might", "must", "shall", "s", "t", "d", "m", "ll", "re", "ve"}
# Light verbs and generic nouns: a target only for synonyms and inflections (cost 0); through a link they
# would collect thousands of unrelated words ("clap" -> put, "hat" -> figure).
GENERIC_TARGETS = {"take", "make", "give", "do", "put", "show", "figure", "character", "say", "perform", "come",
                   "like", "gesture", "call"}
_WORD = re.compile(r"^[a-z]+$")

# WordNet morphy suffix rules (morph.c), per part of speech.
MORPH_RULES = {
    "n": [("s", ""), ("ses", "s"), ("xes", "x"), ("zes", "z"), ("ches", "ch"), ("shes", "sh"), ("men", "man"),
          ("ies", "y")],
    "v": [("s", ""), ("ies", "y"), ("es", "e"), ("es", ""), ("ed", "e"), ("ed", ""), ("ing", "e"), ("ing", "")],
    "a": [("er", ""), ("est", ""), ("er", "e"), ("est", "e")],
    "r": [],
}


class WordNet:
    """The parts of the WordNet database this tool needs: lemma -> synsets (in sense-frequency order),
    synset -> lemmas and pointers, and the morphological exception lists."""

    def __init__(self, root=WORDNET_DIR):
        if not os.path.exists(os.path.join(root, "data.verb")):
            raise SystemExit("wordmap: no WordNet database in %s (Debian: apt-get install wordnet-base)" % root)
        self.root = root
        self.index = {p: {} for p in POS}       # pos -> lemma -> [synset keys]
        self.synsets = {}                       # (pos, offset) -> (lemmas, [(symbol, key)])
        self.exc = {p: {} for p in POS}         # pos -> inflected -> [bases]
        for p in POS:
            self._read_index(p)
            self._read_data(p)
            self._read_exc(p)

    def _lines(self, name):
        with open(os.path.join(self.root, name), encoding="latin-1") as f:
            for line in f:
                if not line.startswith(" "):
                    yield line.rstrip("\n")

    def _read_index(self, p):
        for line in self._lines("index." + POS_FILE[p]):
            f = line.split()
            lemma, n_syn, n_ptr = f[0], int(f[2]), int(f[3])
            offsets = f[4 + n_ptr + 2:]
            assert len(offsets) == n_syn, line
            self.index[p][lemma] = [(p, int(o)) for o in offsets]

    def _read_data(self, p):
        for line in self._lines("data." + POS_FILE[p]):
            f = line.split(" | ")[0].split()
            offset, n_words = int(f[0]), int(f[3], 16)
            lemmas = [re.sub(r"\(.*\)$", "", f[4 + 2 * i]).lower() for i in range(n_words)]
            i = 4 + 2 * n_words
            n_ptr = int(f[i])
            ptrs = []
            for k in range(n_ptr):
                sym, off, tpos = f[i + 1 + 4 * k], int(f[i + 2 + 4 * k]), f[i + 3 + 4 * k]
                ptrs.append((sym, ("a" if tpos == "s" else tpos, off)))
            self.synsets[(p, offset)] = (lemmas, ptrs)

    def _read_exc(self, p):
        for line in self._lines(POS_FILE[p] + ".exc"):
            f = line.split()
            if len(f) >= 2:
                self.exc[p].setdefault(f[0], []).extend(f[1:])

    def morphy(self, word, p):
        """Base forms of `word` as part of speech p that WordNet knows (the word itself first when known)."""
        out = []
        def add(b):
            if b in self.index[p] and b not in out:
                out.append(b)
        add(word)
        for b in self.exc[p].get(word, []):
            add(b)
        for suf, rep in MORPH_RULES[p]:
            if word.endswith(suf) and len(word) > len(suf):
                stem = word[: len(word) - len(suf)] + rep
                add(stem)
                # doubled final consonant: "jogging" -> "jogg" -> "jog"
                if rep == "" and len(stem) >= 3 and stem[-1] == stem[-2] and stem[-1] not in "aeiouls":
                    add(stem[:-1])
        return out

    def bases(self, word):
        """[(pos, base)] of every part of speech. The adjective rules (-er, -est) only apply to a word that is
        no WordNet lemma itself ("bother" is not a comparative of "both", "liver" not of "live")."""
        lemma = any(word in self.index[p] for p in POS)
        return [(p, b) for p in POS for b in self.morphy(word, p) if b == word or p != "a" or not lemma
                or b in self.exc[p].get(word, [])]


def inflection(word, base):
    """The inflection class of `word` with base form `base`: "base", "s", "ing", "ed"."""
    if word == base:
        return "base"
    if word.endswith("ing"):
        return "ing"
    if word.endswith("ed") or not word.endswith("s"):
        return "ed"  # regular or irregular past ("ran")
    return "s"


class Mapper:
    """Maps words outside a vocabulary to the nearest vocabulary word (see the module doc)."""

    def __init__(self, wn, vocabulary):
        self.wn = wn
        self.vocab = [w for w in vocabulary if not w.startswith("<")]
        self.known = set(self.vocab)
        # base lemma -> vocabulary forms with it (the targets), e.g. walk -> [walk, walking, walks]
        self.forms = {}
        for v in self.vocab:
            if v in FUNCTION_WORDS:
                continue
            for p, b in wn.bases(v):
                self.forms.setdefault(b, [])
                if v not in self.forms[b]:
                    self.forms[b].append(v)

    def pick_form(self, word, base, target_base):
        """The vocabulary form of target_base for an input `word` (base form `base`)."""
        forms = sorted(self.forms[target_base])
        want = inflection(word, base)
        classes = {f: inflection(f, target_base) for f in forms}
        for cls in (want, "s", "base", "ing", "ed"):
            for f in forms:
                if classes[f] == cls:
                    return f
        return forms[0]

    def nearest(self, word):
        """(target, explanation) for `word`, or None. `word` must not be in the vocabulary."""
        if not _WORD.match(word) or word in self.known or word in FUNCTION_WORDS or word in STOP_WORDS:
            return None
        bases = self.wn.bases(word)
        for p, b in bases:  # an inflection of a vocabulary word's base form
            if b in self.forms:
                return self.pick_form(word, b, b), "inflection of %s" % b
        # Dijkstra over synsets from every sense of every base form: cost = links + SENSE_COST * sense rank.
        heap, seen = [], {}
        order = 0
        for p, b in bases:
            for rank, key in enumerate(self.wn.index[p][b]):
                if rank * SENSE_COST <= MAX_DISTANCE:
                    heapq.heappush(heap, (rank * SENSE_COST, order, key, b, rank, False, ()))
                    order += 1
        best = None
        while heap:
            cost, _, key, base, rank, hyper, path = heapq.heappop(heap)
            if best is not None and cost > best[0]:
                break
            state = (key, hyper)
            if state in seen:
                continue
            seen[state] = cost
            lemmas, ptrs = self.wn.synsets[key]
            hits = []
            for lem in lemmas:
                if lem in self.forms and (cost == 0 or lem not in GENERIC_TARGETS):
                    # the target's own sense rank of this synset: its primary meanings first
                    senses = self.wn.index[key[0]].get(lem, [])
                    hits.append((senses.index(key) if key in senses else 99, lem))
            if hits:
                trank, lem = min(hits)
                cand = (cost, trank, lem, base, rank, path)
                if best is None or cand[:3] < best[:3]:
                    best = cand
                continue
            for sym, nkey in ptrs:
                c = FOLLOW.get(sym)
                if c is None or nkey not in self.wn.synsets or cost + c > MAX_DISTANCE or (path and sym in HYPERNYMS):
                    continue
                heapq.heappush(heap, (cost + c, order, nkey, base, rank, hyper or sym in HYPERNYMS, path + (sym,)))
                order += 1
        if best is None:
            return None
        cost, _, lem, base, rank, path = best
        names = {"@": "hypernym", "@i": "instance of", "&": "similar to", "^": "see also", "$": "verb group",
                 "+": "derived from", "\\": "pertains to", "=": "attribute"}
        via = " -> ".join(names[sym] for sym in path) or "synonym"
        return self.pick_form(word, base, lem), "%s, sense %d of %s, %s (cost %g)" % (lem, rank + 1, base, via, cost)


def s_form(lemma):
    """The -s form: a verb's third person, a noun's plural (walks, dashes, carries)."""
    if re.search(r"(s|x|z|ch|sh)$", lemma):
        return lemma + "es"
    if re.search(r"[^aeiou]y$", lemma):
        return lemma[:-1] + "ies"
    return lemma + "s"


def inflections(wn, lemma, p):
    """Inflected forms of a base form (regular rules and the exception lists), checked with morphy."""
    forms = set()
    if p in ("v", "n"):
        forms.add(s_form(lemma))
    if p == "v":
        stem = lemma[:-1] if lemma.endswith("e") and not lemma.endswith("ee") else lemma
        forms.update({stem + "ing", (lemma + "d") if lemma.endswith("e") else lemma + "ed"})
        if re.search(r"[^aeiou][aeiou][bdgkmnprt]$", lemma) and len(lemma) <= 5:
            forms.update({lemma + lemma[-1] + "ing", lemma + lemma[-1] + "ed"})
        if re.search(r"[^aeiou]y$", lemma):
            forms.add(lemma[:-1] + "ied")
    for infl, bases in wn.exc[p].items():
        if lemma in bases:
            forms.add(infl)
    return sorted(f for f in forms if _WORD.match(f) and lemma in wn.morphy(f, p))


def build_map(wn, vocabulary):
    """{word: target} for every single-word WordNet lemma and inflection within MAX_DISTANCE of the vocabulary."""
    mapper = Mapper(wn, vocabulary)
    candidates = set()
    for p in POS:
        for lemma in wn.index[p]:
            if _WORD.match(lemma):
                candidates.add(lemma)
                candidates.update(inflections(wn, lemma, p))
    out = {}
    for w in sorted(candidates):
        r = mapper.nearest(w)
        if r is not None:
            out[w] = r[0]
    return out


def vocabulary_markdown(vocabulary, word_map):
    words = [w for w in vocabulary if not w.startswith("<")]
    by_target = {}
    for k, v in word_map.items():
        by_target.setdefault(v, []).append(k)
    lines = ["# The vocabulary of the shipped model", "",
             "Generated by `PYTHONPATH=tools python3 -m bpc_ref.wordmap data/model --vocabulary-md docs/vocabulary.md`"
             " from `data/model/model.json` (\"vocabulary\") and `data/model/word_map.json`.", "",
             "A text is lower-cased and split into words (runs of the letters a-z). Each word is either one of the",
             "%d words below, or mapped to one of them by the word map (%d WordNet 3.0 words: inflections of a" % (
                 len(words), len(word_map)),
             "vocabulary word's base form, synonyms, hypernyms and related words within %d WordNet links;" % MAX_DISTANCE,
             "`bpc generate` prints each mapping on stderr, e.g. `bpc: mapped jog -> jogs`), or unknown (encoded as",
             "`<unk>`, named in a warning). A text in which no word is known or mapped is refused.", "",
             "| word | mapped from (examples; count) |", "|---|---|"]
    for w in words:
        src = sorted(by_target.get(w, []), key=lambda s: (len(s), s))
        ex = ", ".join(src[:8]) + (" ... (%d)" % len(src) if len(src) > 8 else "")
        lines.append("| %s | %s |" % (w, ex))
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("model_dir", help="exported model directory (reads model.json's vocabulary)")
    ap.add_argument("--wordnet", default=WORDNET_DIR, help="WordNet 3.0 database directory (%(default)s)")
    ap.add_argument("--explain", nargs="+", metavar="WORD", help="print each word's mapping and why; write nothing")
    ap.add_argument("--out", help="output file (default MODEL_DIR/word_map.json)")
    ap.add_argument("--vocabulary-md", metavar="FILE", help="also write the vocabulary table (markdown)")
    args = ap.parse_args(argv)
    with open(os.path.join(args.model_dir, "model.json")) as f:
        vocabulary = json.load(f)["vocabulary"]
    wn = WordNet(args.wordnet)
    if args.explain:
        mapper = Mapper(wn, vocabulary)
        for w in args.explain:
            w = w.lower()
            if w in mapper.known:
                print("%s: in the vocabulary" % w)
                continue
            r = mapper.nearest(w)
            print("%s -> %s: %s" % (w, r[0], r[1]) if r else "%s: no vocabulary word within %d links" % (w, MAX_DISTANCE))
        return 0
    word_map = build_map(wn, vocabulary)
    doc = {"format": FORMAT, "format_version": FORMAT_VERSION,
           "source": "WordNet 3.0 (Princeton; Debian wordnet-base), tools/bpc_ref/wordmap.py, max %d links" % MAX_DISTANCE,
           "licence": "derived from WordNet 3.0, Copyright 2006 by Princeton University, used under the WordNet "
                      "3.0 licence (Debian: /usr/share/doc/wordnet-base/copyright)",
           "vocabulary_size": len(vocabulary), "map": word_map}
    out = args.out or os.path.join(args.model_dir, "word_map.json")
    with open(out, "w") as f:
        json.dump(doc, f, indent=0, sort_keys=True)
        f.write("\n")
    print("wordmap: %d words mapped onto %d of %d vocabulary words -> %s" % (
        len(word_map), len(set(word_map.values())), len(vocabulary) - 2, out), file=sys.stderr)
    if args.vocabulary_md:
        with open(args.vocabulary_md, "w") as f:
            f.write(vocabulary_markdown(vocabulary, word_map))
    return 0


if __name__ == "__main__":
    sys.exit(main())
