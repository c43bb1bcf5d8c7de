// bpc/model/text_encoder.hpp - the built-in text encoder (bpc_ref.models.TextEncoder), its tokeniser and
// vocabulary (models.tokenize / models.Vocabulary).
#pragma once

#include <nlohmann/json.hpp>

#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "bpc/core/config.hpp"
#include "bpc/core/tensor.hpp"
#include "bpc/core/weights.hpp"
#include "bpc/model/model_config.hpp"
#include "bpc/nn/linear.hpp"
#include "bpc/nn/transformer.hpp"

namespace bpc::model {

/// models.tokenize: the lower-cased text's runs of a-z are the words; everything else separates words.
/// The text is UTF-8; Python's str.lower() maps two non-ASCII characters into a-z, and so does this:
/// U+212A KELVIN SIGN -> "k" and U+0130 (I with dot above) -> "i" (+ a combining dot, a separator).
inline std::vector<std::string> tokenize(const std::string& text) {
  std::vector<std::string> words;
  std::string cur;
  auto flush = [&] {
    if (!cur.empty()) words.push_back(cur), cur.clear();
  };
  for (size_t i = 0; i < text.size(); ++i) {
    const unsigned char ch = static_cast<unsigned char>(text[i]);
    if (ch >= 'a' && ch <= 'z') {
      cur += static_cast<char>(ch);
    } else if (ch >= 'A' && ch <= 'Z') {
      cur += static_cast<char>(ch - 'A' + 'a');
    } else if (ch == 0xE2 && i + 2 < text.size() && static_cast<unsigned char>(text[i + 1]) == 0x84 &&
               static_cast<unsigned char>(text[i + 2]) == 0xAA) {
      cur += 'k';  // U+212A
      i += 2;
    } else if (ch == 0xC4 && i + 1 < text.size() && static_cast<unsigned char>(text[i + 1]) == 0xB0) {
      cur += 'i';  // U+0130 lowers to "i" + U+0307, and U+0307 ends the word
      flush();
      i += 1;
    } else {
      flush();
    }
  }
  flush();
  return words;
}

/// The word table of a model (model.json "vocabulary": "<pad>", "<unk>", then the words); id = position.
class Vocabulary {
 public:
  static constexpr std::int64_t PAD = 0, UNK = 1;

  /// Result of encode: one id per word (unknown words -> UNK), the words as the model reads them (mapped,
  /// unknown ones as "<unk>"), the words replaced through the word map ({from, to}, in text order, one entry
  /// per occurrence) and the unknown words, in text order.
  struct Encoded {
    std::vector<std::int64_t> ids;
    std::vector<std::string> unknown;
    std::vector<std::pair<std::string, std::string>> mapped;
    std::vector<std::string> read;
    /// Words that are in the vocabulary or mapped into it (ids other than UNK).
    std::int64_t known() const {
      std::int64_t n = 0;
      for (auto id : ids) n += id != UNK;
      return n;
    }
  };

  Vocabulary() = default;
  /// The full table; words[0] must be "<pad>" and words[1] "<unk>"; duplicates are errors.
  explicit Vocabulary(std::vector<std::string> words) : words_(std::move(words)) {
    BPC_CHECK(words_.size() >= 2 && words_[0] == "<pad>" && words_[1] == "<unk>",
              "vocabulary: must start with \"<pad>\", \"<unk>\"");
    for (size_t i = 0; i < words_.size(); ++i) {
      BPC_CHECK(index_.emplace(words_[i], static_cast<std::int64_t>(i)).second, "vocabulary: duplicate word '",
                words_[i], "'");
    }
  }
  /// From a JSON array of strings (model.json "vocabulary").
  static Vocabulary from_json(const nlohmann::json& j) {
    BPC_CHECK(j.is_array(), "vocabulary: expected an array of words, got ", j.type_name());
    std::vector<std::string> w;
    for (const auto& e : j) {
      BPC_CHECK(e.is_string(), "vocabulary: expected an array of words, got an element ", e.dump());
      w.push_back(e.get<std::string>());
    }
    return Vocabulary(std::move(w));
  }

  /// The word map (a model directory's word_map.json): words outside the vocabulary -> a vocabulary word.
  /// Every key must be a word of a-z outside the vocabulary, every value a word of it (not <pad> / <unk>);
  /// an error names the offending entry. Replaces any previous map.
  void set_word_map(std::unordered_map<std::string, std::string> map) {
    for (const auto& kv : map) {
      BPC_CHECK(!kv.first.empty() && tokenize(kv.first) == std::vector<std::string>{kv.first}, "word map: key '",
                kv.first, "' is not a word of the letters a-z");
      BPC_CHECK(!index_.count(kv.first), "word map: '", kv.first, "' is in the vocabulary (only words outside it are mapped)");
      auto it = index_.find(kv.second);
      BPC_CHECK(it != index_.end() && it->second != PAD && it->second != UNK, "word map: '", kv.first, "' -> '",
                kv.second, "': the target is not a word of the vocabulary");
    }
    map_ = std::move(map);
  }
  const std::unordered_map<std::string, std::string>& word_map() const { return map_; }

  /// models.Vocabulary.encode (+ the word map): throws bpc::Error for a text without words or with more than
  /// max_words words. A word outside the vocabulary takes its word map target, else UNK.
  Encoded encode(const std::string& text, std::int64_t max_words) const {
    const auto words = tokenize(text);
    BPC_CHECK(!words.empty(), "text '", text, "' has no words (words are runs of the letters a-z)");
    BPC_CHECK(static_cast<std::int64_t>(words.size()) <= max_words, "text has ", words.size(),
              " words, the model takes at most ", max_words);
    Encoded e;
    for (const auto& w : words) {
      auto it = index_.find(w);
      if (it == index_.end()) {
        auto m = map_.find(w);
        if (m != map_.end()) {
          e.ids.push_back(index_.at(m->second));
          e.mapped.emplace_back(w, m->second);
          e.read.push_back(m->second);
        } else {
          e.ids.push_back(UNK);
          e.unknown.push_back(w);
          e.read.push_back(words_[UNK]);
        }
      } else {
        e.ids.push_back(it->second);
        e.read.push_back(w);
      }
    }
    return e;
  }

  std::int64_t size() const { return static_cast<std::int64_t>(words_.size()); }
  const std::string& word(std::int64_t id) const {
    BPC_CHECK(id >= 0 && id < size(), "vocabulary: id ", id, " outside [0, ", size(), ")");
    return words_[static_cast<size_t>(id)];
  }
  /// Id of `w`, or UNK.
  std::int64_t id(const std::string& w) const {
    auto it = index_.find(w);
    return it == index_.end() ? UNK : it->second;
  }
  const std::vector<std::string>& words() const { return words_; }

 private:
  std::vector<std::string> words_;
  std::unordered_map<std::string, std::int64_t> index_;
  std::unordered_map<std::string, std::string> map_;
};

/// Text encoder: token embedding + learned positions -> skip transformer encoder (final norm) -> mean over
/// the words -> out_proj. Tensors: token_embedding [vocab, d], pos [max_words, d], encoder.*, out_proj.
/// Immutable after construction; one Workspace per thread.
class TextEncoder {
 public:
  struct Workspace {
    nn::SkipTransformer::Scratch st;
    Mat h;       ///< [W, d]
    Mat pooled;  ///< [1, d]
  };

  TextEncoder() = default;
  TextEncoder(const Config& cfg, WeightMap w) : TextEncoder(TextEncoderConfig::from(cfg), std::move(w)) {}
  TextEncoder(const TextEncoderConfig& c, WeightMap w) : c_(c) {
    token_embedding_ = w.take_mat("token_embedding", c.vocab_size, c.d_model);
    pos_ = w.take_mat("pos", c.max_words, c.d_model);
    encoder_ = nn::SkipTransformer(w.scope("encoder."), {c.d_model, c.n_heads, c.ff_size, c.n_layers, false, true});
    out_proj_ = nn::Linear(w.scope("out_proj."), c.d_model, c.text_dim);
    detail::check_scope_used(w, "TextEncoder");
  }

  /// ids (1 to max_words word ids, all real words) -> emb [1, text_dim].
  void forward(const std::vector<std::int64_t>& ids, Mat& emb, Workspace& ws) const {
    const std::int64_t n = static_cast<std::int64_t>(ids.size());
    BPC_CHECK(n >= 1 && n <= c_.max_words, "TextEncoder: ", n, " words, the model takes 1 to ", c_.max_words);
    ws.h.resize(n, c_.d_model);
    for (std::int64_t i = 0; i < n; ++i) {
      BPC_CHECK(ids[i] >= 0 && ids[i] < c_.vocab_size, "TextEncoder: word id ", ids[i], " outside the vocabulary [0, ",
                c_.vocab_size, ")");
      ws.h.row(i) = token_embedding_.row(ids[i]) + pos_.row(i);
    }
    encoder_.forward_(ws.h, nullptr, nullptr, nullptr, nullptr, nullptr, ws.st);
    ws.pooled.resize(1, c_.d_model);
    ws.pooled = ws.h.colwise().sum() / static_cast<float>(n);
    out_proj_.forward(ws.pooled, emb);
  }

  /// Tokenises `text` with `vocab` (and its word map), encodes it into emb [1, text_dim] and returns the
  /// encoding (unknown words, each encoded as <unk>, and mapped words: the caller decides whether to report
  /// them). Throws bpc::Error for empty or too long texts and for a text in which no word is known.
  Vocabulary::Encoded embed(const Vocabulary& vocab, const std::string& text, Mat& emb, Workspace& ws) const {
    BPC_CHECK(vocab.size() == c_.vocab_size, "TextEncoder: vocabulary has ", vocab.size(), " words, the model ",
              c_.vocab_size);
    Vocabulary::Encoded e = vocab.encode(text, c_.max_words);
    check_known(e, text);
    forward(e.ids, emb, ws);
    return e;
  }

  /// Throws bpc::Error when no word of an encoded text is known (every id is <unk>): such a text would give a
  /// generic motion that has nothing to do with it.
  static void check_known(const Vocabulary::Encoded& e, const std::string& text) {
    if (e.known() > 0) return;
    std::string list;
    for (const auto& w : e.unknown) list += (list.empty() ? "" : ", ") + w;
    fail("text '", text, "': no word is known to the model (unknown: ", list,
         "); use words of its vocabulary (model.json \"vocabulary\", docs/vocabulary.md) or words its word map "
         "knows");
  }

  const TextEncoderConfig& config() const { return c_; }

 private:
  TextEncoderConfig c_;
  Mat token_embedding_, pos_;
  nn::SkipTransformer encoder_;
  nn::Linear out_proj_;
};

}  // namespace bpc::model
