"""tools/bpc_ref/wordmap.py (the word map of the shipped model) and the Python pipeline's use of it."""
import json
import os
import unittest

from bpc_ref import wordmap

ROOT = os.path.join(os.path.dirname(__file__), "..", "..")
MODEL = os.path.join(ROOT, "data", "model")


def load(name):
    with open(os.path.join(MODEL, name)) as f:
        return json.load(f)


class ShippedWordMap(unittest.TestCase):
    def test_entries_are_consistent_with_the_vocabulary(self):
        vocab = load("model.json")["vocabulary"]
        doc = load("word_map.json")
        self.assertEqual(doc["format"], "bpc-word-map")
        self.assertEqual(doc["format_version"], 1)
        self.assertEqual(doc["vocabulary_size"], len(vocab))
        known = set(vocab) - {"<pad>", "<unk>"}
        for k, v in doc["map"].items():
            self.assertNotIn(k, known)
            self.assertIn(v, known, k)
            self.assertRegex(k, r"^[a-z]+$")
        self.assertEqual(doc["map"]["jogging"], "jogs")
        self.assertEqual(doc["map"]["strolls"], "walks")
        self.assertNotIn("qwerty", doc["map"])


@unittest.skipUnless(os.path.exists(os.path.join(wordmap.WORDNET_DIR, "data.verb")),
                     "WordNet not installed (Debian wordnet-base; scripts/setup.sh --python)")
class Mapper(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.vocab = load("model.json")["vocabulary"]
        cls.mapper = wordmap.Mapper(wordmap.WordNet(), cls.vocab)

    def nearest(self, w):
        r = self.mapper.nearest(w)
        return r[0] if r else None

    def test_inflections_synonyms_hypernyms(self):
        self.assertEqual(self.nearest("jog"), "jogs")        # inflection of a vocabulary word's base form
        self.assertEqual(self.nearest("jogging"), "jogs")
        self.assertEqual(self.nearest("ran"), "runs")        # irregular (verb.exc)
        self.assertEqual(self.nearest("strolls"), "walks")   # hypernym
        self.assertEqual(self.nearest("strolling"), "walking")  # keeps the -ing form the vocabulary has
        self.assertEqual(self.nearest("kid"), "child")       # synonym
        self.assertEqual(self.nearest("bigger"), "big")
        for w in ("qwerty", "then", "on", "walks", "bother"):  # unknown, stop words, known, no false comparative
            self.assertIsNone(self.nearest(w), w)

    def test_the_shipped_map_is_what_the_tool_makes(self):
        shipped = load("word_map.json")["map"]
        for w in ("jog", "jogging", "strolls", "ambles", "sprinting", "glad", "lady", "tosses", "crouching"):
            self.assertEqual(shipped.get(w), self.nearest(w), w)


class PipelineEmbed(unittest.TestCase):
    def test_mapped_and_refused(self):
        try:
            from bpc_ref.pipeline import Model
        except ImportError as e:  # torch missing
            self.skipTest(str(e))
        m = Model(MODEL)
        self.assertEqual(m.word_map["jogging"], "jogs")
        self.assertTrue(bool((m.embed("a person jogging") == m.embed("a person jogs")).all()))
        with self.assertRaisesRegex(ValueError, "no word is known"):
            m.embed("qwerty")


if __name__ == "__main__":
    unittest.main()
