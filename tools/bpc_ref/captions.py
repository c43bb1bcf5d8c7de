"""Captions from the Bandai-Namco content + style labels (the release has no free text).

``captions_for(content, style)`` returns a fixed, deterministic list of >= 4 distinct lowercase phrasings
that combine a style adjective/adverb with a content verb phrase; ``sample_caption(content, style, rng)``
picks one with a seeded ``random.Random``; ``vocabulary()`` lists every word the generator can emit.
Label names are the cfg names without the "dataset-N_" prefix.
"""
from __future__ import annotations

import random
import re
from typing import Dict, List

# content -> verb phrases (third person singular)
CONTENT_PHRASES: Dict[str, List[str]] = {
    "walk": ["walks forward", "walks", "walks straight ahead", "takes a walk forward"],
    "walk-turn-left": ["walks and turns left", "walks forward and turns to the left", "walks in a left turn",
                       "turns left while walking"],
    "walk-turn-right": ["walks and turns right", "walks forward and turns to the right",
                        "walks in a right turn", "turns right while walking"],
    "run": ["runs forward", "runs", "jogs forward", "runs straight ahead"],
    "dash": ["dashes forward", "sprints forward", "dashes", "runs forward very fast"],
    "walk-back": ["walks backward", "walks backwards", "steps backward", "walks back"],
    "walk-left": ["walks to the left", "walks sideways to the left", "steps to the left", "moves to the left"],
    "walk-right": ["walks to the right", "walks sideways to the right", "steps to the right",
                   "moves to the right"],
    "wave-both-hands": ["waves both hands", "waves with both hands", "waves both arms",
                        "raises both hands and waves"],
    "wave-left-hand": ["waves the left hand", "waves with the left hand", "waves their left hand",
                       "raises the left hand and waves"],
    "wave-right-hand": ["waves the right hand", "waves with the right hand", "waves their right hand",
                        "raises the right hand and waves"],
    "raise-up-both-hands": ["raises both hands", "raises both hands up", "lifts both arms up",
                            "puts both hands up"],
    "raise-up-left-hand": ["raises the left hand", "raises the left hand up", "lifts the left arm up",
                           "puts the left hand up"],
    "raise-up-right-hand": ["raises the right hand", "raises the right hand up", "lifts the right arm up",
                            "puts the right hand up"],
    "bow": ["bows", "bows politely", "takes a bow", "bends forward in a bow"],
    "bye": ["waves goodbye", "says goodbye with a wave", "waves a hand to say bye", "gives a goodbye wave"],
    "byebye": ["waves goodbye with big waves", "waves bye bye", "waves a hand back and forth to say goodbye",
               "says bye bye with a hand"],
    "guide": ["gestures to guide someone", "points the way", "shows the way with a hand",
              "guides someone with a hand gesture"],
    "respond": ["responds with a gesture", "answers with a nod and a gesture", "reacts and responds",
                "gives a response"],
    "call": ["calls someone over", "beckons someone to come", "calls out and waves someone over",
             "gestures for someone to come"],
    "punch": ["punches", "throws a punch", "punches forward", "strikes with a fist"],
    "kick": ["kicks", "kicks forward", "throws a kick", "kicks with a leg"],
    "slash": ["slashes with a sword", "swings a sword", "makes a slashing attack", "slashes"],
    "dance-short": ["dances", "performs a short dance", "dances to music", "does a dance"],
    "dance-long": ["dances", "performs a long dance", "dances to music", "does a dance"],
}

# style -> (adjectives for the subject, adverbs / manner phrases)
STYLE_WORDS: Dict[str, tuple] = {
    "normal": (["", "normal", "ordinary"], ["normally", "in a normal way"]),
    "active": (["energetic", "active", "lively"], ["energetically", "actively"]),
    "elderly": (["elderly", "old"], ["like an old person", "slowly like an elderly person"]),
    "old": (["old", "elderly"], ["like an old person", "slowly like an old person"]),
    "exhausted": (["exhausted", "tired"], ["wearily", "in an exhausted way"]),
    "tired": (["tired", "weary"], ["tiredly", "wearily"]),
    "feminine": (["feminine", "graceful"], ["in a feminine way", "gracefully"]),
    "masculine": (["masculine", "manly"], ["in a masculine way", "in a manly way"]),
    "masculinity": (["masculine", "manly"], ["in a masculine way", "in a manly way"]),
    "youthful": (["youthful", "young"], ["youthfully", "in a youthful way"]),
    "childish": (["childish", "childlike"], ["like a child", "in a childish way"]),
    "happy": (["happy", "cheerful"], ["happily", "cheerfully"]),
    "sad": (["sad", "gloomy"], ["sadly", "in a sad way"]),
    "angry": (["angry", "furious"], ["angrily", "in an angry way"]),
    "proud": (["proud", "confident"], ["proudly", "with pride"]),
    "not-confident": (["shy", "timid", "insecure"], ["timidly", "without confidence"]),
    "musical": (["musical", "rhythmic"], ["rhythmically", "in a musical way"]),
    "giant": (["giant", "huge"], ["like a giant", "with heavy giant steps"]),
    "chimpira": (["thuggish", "cocky"], ["like a thug", "in a cocky way"]),
}

SUBJECTS = ["a person", "someone", "a man", "a woman", "the character", "a figure"]
_WORD = re.compile(r"[a-z]+")


def _article(adj: str) -> str:
    return "an" if adj[:1] in "aeiou" else "a"


def _strip_prefix(label: str) -> str:
    return re.sub(r"^dataset-\d+_", "", label.strip())


def captions_for(content: str, style: str) -> List[str]:
    """All phrasings for one (content, style) pair, deterministic order, distinct, lowercase."""
    content, style = _strip_prefix(content), _strip_prefix(style)
    if content not in CONTENT_PHRASES:
        raise KeyError(f"unknown content label {content!r}")
    if style not in STYLE_WORDS:
        raise KeyError(f"unknown style label {style!r}")
    verbs = CONTENT_PHRASES[content]
    adjs, advs = STYLE_WORDS[style]
    nouns = ["person", "man", "woman", "character", "figure"]
    subjects = SUBJECTS
    if style == "feminine":        # avoid "a feminine man" / "a masculine woman"
        nouns = [n for n in nouns if n != "man"]
        subjects = [x for x in SUBJECTS if x != "a man"]
    elif style in ("masculine", "masculinity"):
        nouns = [n for n in nouns if n != "woman"]
        subjects = [x for x in SUBJECTS if x != "a woman"]
    out: List[str] = []
    for i, v in enumerate(verbs):
        a = adjs[i % len(adjs)]
        n = nouns[i % len(nouns)]
        if a:
            out.append(f"{_article(a)} {a} {n} {v}")
        else:
            out.append(f"{subjects[i % len(subjects)]} {v}")
        out.append(f"{subjects[(i + 1) % len(subjects)]} {v} {advs[i % len(advs)]}")
    if adjs[0]:
        out.append(f"the {adjs[-1]} character {verbs[0]}")
    seen, uniq = set(), []
    for c in out:
        c = " ".join(c.split())
        if c not in seen:
            seen.add(c)
            uniq.append(c)
    return uniq


def sample_caption(content: str, style: str, rng: random.Random) -> str:
    return rng.choice(captions_for(content, style))


def vocabulary() -> List[str]:
    """Every word the generator can emit (sorted)."""
    words = set()
    for c in CONTENT_PHRASES:
        for s in STYLE_WORDS:
            for cap in captions_for(c, s):
                words.update(_WORD.findall(cap))
    return sorted(words)
