// Model components (include/bpc/model) against tools/bpc_ref/golden_models.py: tiny random models (every
// parameter random, the ControlNet's zero-initialised projections included), float64 references.
// Tolerances are per element |got - ref| <= tol * (1 + |ref|), stated next to each test. Every check uses
// tol 1e-5: the measured float32-vs-float64 errors (printed by each check) are 4e-8 .. 2e-6, so the margin is
// 5x or more everywhere (the PAE decoder's curves, at 1.9e-6, are the closest).
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <map>
#include <thread>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "bpc/model/all.hpp"
#include "golden.hpp"
#include "malloc_count.hpp"

using namespace bpc;
using namespace bpc::model;
using bpc::test::data_path;
using bpc::test::expect_close;
using bpc::test::Golden;

using bpc::test::count_mallocs;
using bpc::test::kCountMallocs;

namespace {

Config config_of(const Golden& g) {
  std::string s;
  for (auto v : g.z.at("in.config_json").values<std::int64_t>()) s += static_cast<char>(v);
  return Config::parse(s, "golden config");
}

double scalar(const Golden& g, const std::string& name) { return g.z.at("in." + name).values<double>()[0]; }

std::vector<std::int64_t> ints(const Golden& g, const std::string& name) {
  return g.z.at("in." + name).values<std::int64_t>();
}

/// A WeightMap over the golden file's "w." tensors with some of them replaced (tests of bad / zero weights).
WeightMap edited_weights(const Golden& g, const std::string& prefix,
                         const std::function<void(std::map<std::string, NpyArray>&)>& edit) {
  std::map<std::string, NpyArray> a = g.z.with_prefix(prefix).arrays();
  edit(a);
  return WeightMap(NpzFile::from_arrays(std::move(a), "edited " + prefix));
}

}  // namespace

// ============================================================================================ MotionVAE

// Encoder (3-block encoder + final norm + projection) and decoder (3 decoder blocks + final layer): tol 1e-5.
// Run for both latent layouts (model_vae: MLD's global tokens; model_vae_aligned: time-aligned tokens).
static void check_vae_golden(const char* name) {
  SCOPED_TRACE(name);
  Golden g(name);
  WeightMap w = g.weights();
  MotionVAE vae(config_of(g), w);
  w.finish();
  MotionVAE::Workspace ws;
  Mat mu, logvar, y;
  for (int rep = 0; rep < 2; ++rep) {  // the second run reuses the workspace
    vae.encode(g.in("x"), mu, logvar, ws);
    expect_close(mu, g, "mu", 1e-5);
    expect_close(logvar, g, "logvar", 1e-5);
    vae.decode(g.in("z"), 7, y, ws);
    expect_close(y, g, "decoded", 1e-5);
  }
  vae.encode(g.in("x_max"), mu, logvar, ws);
  expect_close(mu, g, "mu_max", 1e-5);
  vae.decode(g.in("z"), 12, y, ws);
  expect_close(y, g, "decoded_max", 1e-5);
  vae.decode(g.in("z"), 1, y, ws);
  expect_close(y, g, "decoded_1", 1e-5);

  // Latent statistics and the un-normalisation z * std + mean.
  Mat z = g.in("z");
  vae.denormalise_latent_(z);
  const Mat z0 = g.in("z"), m = g.weights().take_mat("latent_mean", 2, 4), sd = g.weights().take_mat("latent_std", 2, 4);
  EXPECT_EQ(vae.latent_mean(), m);
  EXPECT_EQ(vae.latent_std(), sd);
  EXPECT_LE((z - (z0.array() * sd.array() + m.array()).matrix()).cwiseAbs().maxCoeff(), 1e-6f);

  // Bad inputs.
  EXPECT_THROW(vae.decode(g.in("z"), 0, y, ws), Error);
  EXPECT_THROW(vae.decode(g.in("z"), 13, y, ws), Error);
  EXPECT_THROW(vae.decode(Mat::Zero(3, 4), 5, y, ws), Error);
  EXPECT_THROW(vae.encode(Mat::Zero(13, 10), mu, logvar, ws), Error);
  EXPECT_THROW(vae.encode(Mat::Zero(5, 9), mu, logvar, ws), Error);
  EXPECT_THROW(vae.encode(Mat::Zero(0, 10), mu, logvar, ws), Error);
}

TEST(GoldenModels, MotionVAE) { check_vae_golden("model_vae"); }
TEST(GoldenModels, MotionVAETimeAligned) { check_vae_golden("model_vae_aligned"); }

// The interpolation matrix: rows sum to 1, token centres map to that token alone, the pooling rows sum to 1.
TEST(Models, TimeAlignmentMatrix) {
  Mat a, p;
  bpc::model::time_alignment(8, 4, false, a);  // tokens at frames 0.5, 2.5, 4.5, 6.5
  ASSERT_EQ(a.rows(), 8);
  ASSERT_EQ(a.cols(), 4);
  for (int t = 0; t < 8; ++t) EXPECT_NEAR(a.row(t).sum(), 1.0f, 1e-6f);
  EXPECT_FLOAT_EQ(a(0, 0), 1.0f);   // before the first centre: clamped to token 0
  EXPECT_FLOAT_EQ(a(7, 3), 1.0f);   // after the last centre: token 3
  EXPECT_FLOAT_EQ(a(1, 0), 0.75f);  // frame 1 lies a quarter of the way from token 0 (0.5) to token 1 (2.5)
  EXPECT_FLOAT_EQ(a(1, 1), 0.25f);
  bpc::model::time_alignment(8, 4, true, p);
  ASSERT_EQ(p.rows(), 4);
  ASSERT_EQ(p.cols(), 8);
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(p.row(i).sum(), 1.0f, 1e-6f);
  EXPECT_GT(p(1, 2), p(1, 0));  // a token's window favours its own segment
  bpc::model::time_alignment(1, 4, false, a);  // one frame, more tokens than frames: still a convex combination
  EXPECT_NEAR(a.row(0).sum(), 1.0f, 1e-6f);
}

// The time-invariant layout (frames_per_token 4, max_frames 12, n_latent 3): the token count follows the length.
// Encode at 5 frames (2 tokens) and 12 (3), decode 1 frame (1 token), 7 (2), 12 (3); tol 1e-5.
TEST(GoldenModels, MotionVAEFramesPerToken) {
  Golden g("model_vae_fpt");
  WeightMap w = g.weights();
  MotionVAE vae(config_of(g), w);
  w.finish();
  EXPECT_EQ(vae.config().frames_per_token, 4);
  EXPECT_EQ(vae.tokens_for(1), 1);
  EXPECT_EQ(vae.tokens_for(5), 2);
  EXPECT_EQ(vae.tokens_for(12), 3);
  MotionVAE::Workspace ws;
  Mat mu, logvar, y;
  for (int rep = 0; rep < 2; ++rep) {  // alternating lengths reuse one workspace
    vae.encode(g.in("x"), mu, logvar, ws);
    expect_close(mu, g, "mu", 1e-5);
    expect_close(logvar, g, "logvar", 1e-5);
    vae.encode(g.in("x_max"), mu, logvar, ws);
    expect_close(mu, g, "mu_max", 1e-5);
    expect_close(logvar, g, "logvar_max", 1e-5);
    for (int t : {1, 7, 12}) {
      vae.decode(g.in("z_" + std::to_string(t)), t, y, ws);
      expect_close(y, g, "decoded_" + std::to_string(t), 1e-5);
    }
  }
  // A clip of n tokens un-normalises with the first n rows of the statistics.
  Mat z = g.in("z_7");
  const Mat z0 = z, m = vae.latent_mean(), sd = vae.latent_std();
  vae.denormalise_latent_(z);
  EXPECT_LE((z - (z0.array() * sd.topRows(2).array() + m.topRows(2).array()).matrix()).cwiseAbs().maxCoeff(), 1e-6f);
  Mat too_many = Mat::Zero(4, 4);
  EXPECT_THROW(vae.denormalise_latent_(too_many), Error);
  // The token count must match the length.
  try {
    vae.decode(g.in("z_7"), 12, y, ws);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("2 latent tokens for 12 frames, expected 3"), std::string::npos) << e.what();
  }
  EXPECT_THROW(vae.decode(g.in("z_12"), 7, y, ws), Error);
  EXPECT_THROW(vae.decode(g.in("z_1"), 5, y, ws), Error);
}

// frames_per_token needs time_aligned and n_latent = ceil(max_frames / frames_per_token).
TEST(Models, FramesPerTokenConfigErrors) {
  Golden g("model_vae_fpt");
  auto error_of = [&](const std::function<void(nlohmann::json&)>& edit) -> std::string {
    nlohmann::json j = config_of(g).json();
    edit(j);
    try {
      MotionVAE vae(Config(j, "model.json", "components.vae.config"), g.weights());
    } catch (const Error& e) {
      return e.what();
    }
    return "(no error)";
  };
  EXPECT_NE(error_of([](nlohmann::json& j) { j["time_aligned"] = false; }).find("frames_per_token: needs time_aligned"),
            std::string::npos);
  EXPECT_EQ(error_of([](nlohmann::json& j) { j["frames_per_token"] = 5; }), "(no error)");  // ceil(12 / 5) = 3
  EXPECT_NE(error_of([](nlohmann::json& j) { j["frames_per_token"] = 6; })
                .find("n_latent: 3 must be ceil(max_frames / frames_per_token) = 2"),
            std::string::npos);
  EXPECT_NE(error_of([](nlohmann::json& j) { j["frames_per_token"] = -1; }).find("frames_per_token: must be >= 0"),
            std::string::npos);
}

// latent_tokens and the fixed-duration alignment (token i centred at frame (i + 0.5) fpt - 0.5).
TEST(Models, LatentTokensAndFixedDurationAlignment) {
  EXPECT_EQ(latent_tokens(7, 3, 0), 3);
  EXPECT_EQ(latent_tokens(1, 3, 4), 1);
  EXPECT_EQ(latent_tokens(4, 3, 4), 1);
  EXPECT_EQ(latent_tokens(5, 3, 4), 2);
  EXPECT_EQ(latent_tokens(12, 3, 4), 3);
  EXPECT_EQ(latent_tokens(100, 3, 4), 3);  // clamped to n_latent
  Mat a, p;
  bpc::model::time_alignment(10, 3, false, a, 4);  // centres at frames 1.5, 5.5, 9.5 whatever the length
  ASSERT_EQ(a.rows(), 10);
  ASSERT_EQ(a.cols(), 3);
  for (int t = 0; t < 10; ++t) EXPECT_NEAR(a.row(t).sum(), 1.0f, 1e-6f);
  EXPECT_FLOAT_EQ(a(0, 0), 1.0f);
  EXPECT_FLOAT_EQ(a(3, 0), 0.625f);  // (3 + 0.5) / 4 - 0.5 = 0.375
  EXPECT_FLOAT_EQ(a(3, 1), 0.375f);
  EXPECT_FLOAT_EQ(a(9, 2), 0.875f);  // 2.0 - 0.125: just before the last centre
  bpc::model::time_alignment(5, 2, false, a, 4);  // the same frames of a shorter clip: the same weights
  EXPECT_FLOAT_EQ(a(3, 0), 0.625f);
  EXPECT_FLOAT_EQ(a(4, 1), 0.625f);  // (4.5 / 4 - 0.5) = 0.625 -> token 1 gets 0.625
  bpc::model::time_alignment(5, 2, true, p, 4);
  for (int i = 0; i < 2; ++i) EXPECT_NEAR(p.row(i).sum(), 1.0f, 1e-6f);
}

TEST(Models, VaeAllocatesNothingAfterFirstCall) {
  if (!kCountMallocs) GTEST_SKIP() << "malloc is the sanitizer's: allocations are not counted";
  for (const char* name : {"model_vae", "model_vae_aligned", "model_vae_fpt"}) {
    SCOPED_TRACE(name);
    Golden g(name);
    MotionVAE vae(config_of(g), g.weights());
    MotionVAE::Workspace ws;
    Mat mu, logvar, y;
    const Mat x = g.in("x"), z = g.in(g.has_in("z") ? "z" : "z_7");  // model_vae_fpt: 7 frames = 2 tokens
    auto run = [&] {
      vae.encode(x, mu, logvar, ws);
      vae.decode(z, 7, y, ws);
    };
    run();
    EXPECT_EQ(count_mallocs(run), 0);
  }
}

TEST(Models, LoadErrorsNameTheProblem) {
  Golden g("model_vae");
  // Missing config key.
  nlohmann::json j = config_of(g).json();
  j.erase("latent_dim");
  try {
    MotionVAE vae(Config(j, "model.json", "components.vae.config"), g.weights());
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("components.vae.config.latent_dim: missing"), std::string::npos) << e.what();
  }
  // Unknown tensor.
  try {
    MotionVAE vae(config_of(g), edited_weights(g, "w.", [](auto& a) { a["extra.weight"] = make_f32_array({2}, {1, 2}); }));
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'extra.weight'"), std::string::npos) << e.what();
  }
  // Missing tensor.
  try {
    MotionVAE vae(config_of(g), edited_weights(g, "w.", [](auto& a) { a.erase("mem_pos"); }));
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("missing tensor 'mem_pos'"), std::string::npos) << e.what();
  }
  // Wrong shape.
  try {
    MotionVAE vae(config_of(g), edited_weights(g, "w.", [](auto& a) { a["latent_std"] = make_f32_array({4, 2}, std::vector<float>(8, 1.0f)); }));
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'latent_std' has shape [4, 2], expected [2, 4]"), std::string::npos)
        << e.what();
  }
}

// ============================================================================================ TextEncoder

// tol 1e-5 (3-block encoder, mean pool, projection).
TEST(GoldenModels, TextEncoder) {
  Golden g("model_text");
  WeightMap w = g.weights();
  TextEncoder te(config_of(g), w);
  w.finish();
  TextEncoder::Workspace ws;
  Mat emb;
  for (int i = 0; i < 3; ++i) {
    te.forward(ints(g, "ids." + std::to_string(i)), emb, ws);
    expect_close(emb, g, "emb." + std::to_string(i), 1e-5);
  }
  EXPECT_THROW(te.forward({}, emb, ws), Error);
  EXPECT_THROW(te.forward({2, 3, 4, 5, 6, 7, 8}, emb, ws), Error);  // max_words 6
  EXPECT_THROW(te.forward({2, 99}, emb, ws), Error);
}

// Exact: tokens, ids and unknown words as bpc_ref.models.Vocabulary.encode (data/golden/model_tokenize.json).
TEST(GoldenModels, Tokenizer) {
  std::ifstream f(data_path("golden/model_tokenize.json"));
  ASSERT_TRUE(f.good());
  const nlohmann::json j = nlohmann::json::parse(f);
  const Vocabulary vocab = Vocabulary::from_json(j["vocabulary"]);
  const std::int64_t max_words = j["max_words"].get<std::int64_t>();
  for (const auto& c : j["cases"]) {
    const std::string text = c["text"].get<std::string>();
    EXPECT_EQ(tokenize(text), c["words"].get<std::vector<std::string>>()) << text;
    if (c["ids"].is_null()) {
      EXPECT_THROW(vocab.encode(text, max_words), Error) << text;
      continue;
    }
    const auto e = vocab.encode(text, max_words);
    EXPECT_EQ(e.ids, c["ids"].get<std::vector<std::int64_t>>()) << text;
    EXPECT_EQ(e.unknown, c["unknown"].get<std::vector<std::string>>()) << text;
  }
  for (const auto& t : j["errors"]) EXPECT_THROW(vocab.encode(t.get<std::string>(), max_words), Error) << t;
  EXPECT_THROW(Vocabulary({"a", "b"}), Error);
  EXPECT_THROW(Vocabulary({"<pad>", "<unk>", "a", "a"}), Error);

  // embed(): tokenise + encode, unknown words reported back.
  Golden g("model_text");
  TextEncoder te(config_of(g), g.weights());
  TextEncoder::Workspace ws;
  Mat emb;
  const auto unknown = te.embed(vocab, "The person MOONWALKS", emb, ws).unknown;
  EXPECT_EQ(unknown, std::vector<std::string>{"moonwalks"});
  EXPECT_EQ(emb.rows(), 1);
  EXPECT_EQ(emb.cols(), 12);
  EXPECT_THROW(te.embed(vocab, "", emb, ws), Error);
  // A text in which no word is known is refused (it would give a generic motion).
  try {
    te.embed(vocab, "qwerty zorble", emb, ws);
    ADD_FAILURE() << "no error for a text without known words";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("text 'qwerty zorble': no word is known to the model (unknown: qwerty, zorble)"),
              std::string::npos)
        << e.what();
  }
}

// The word map: words outside the vocabulary read as vocabulary words; every entry is checked.
TEST(Vocabulary, WordMap) {
  Vocabulary v({"<pad>", "<unk>", "a", "person", "runs", "walks"});
  v.set_word_map({{"jogging", "runs"}, {"strolls", "walks"}});
  const auto e = v.encode("A person jogging, strolls and qwerty", 10);
  EXPECT_EQ(e.ids, (std::vector<std::int64_t>{2, 3, 4, 5, Vocabulary::UNK, Vocabulary::UNK}));
  EXPECT_EQ(e.read, (std::vector<std::string>{"a", "person", "runs", "walks", "<unk>", "<unk>"}));
  ASSERT_EQ(e.mapped.size(), 2u);
  EXPECT_EQ(e.mapped[0], (std::pair<std::string, std::string>{"jogging", "runs"}));
  EXPECT_EQ(e.mapped[1], (std::pair<std::string, std::string>{"strolls", "walks"}));
  EXPECT_EQ(e.unknown, (std::vector<std::string>{"and", "qwerty"}));
  EXPECT_EQ(e.known(), 4);
  EXPECT_EQ(v.encode("jogging", 10).known(), 1);  // a mapped word alone is known
  EXPECT_EQ(v.encode("qwerty", 10).known(), 0);
  auto err = [&](std::unordered_map<std::string, std::string> m) {
    try {
      v.set_word_map(std::move(m));
    } catch (const Error& ex) {
      return std::string(ex.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(err({{"jog", "flies"}}).find("word map: 'jog' -> 'flies': the target is not a word of the vocabulary"),
            std::string::npos);
  EXPECT_NE(err({{"jog", "<unk>"}}).find("the target is not a word"), std::string::npos);
  EXPECT_NE(err({{"runs", "walks"}}).find("'runs' is in the vocabulary"), std::string::npos);
  EXPECT_NE(err({{"two words", "walks"}}).find("key 'two words' is not a word"), std::string::npos);
  EXPECT_NE(err({{"", "walks"}}).find("is not a word"), std::string::npos);
  EXPECT_EQ(v.word_map().size(), 2u);  // a failed set keeps the previous map
}

// ============================================================================================ Denoiser

// tol 1e-5 (time MLP + 3-block encoder + final norm + latent_post).
TEST(GoldenModels, Denoiser) {
  Golden g("model_denoiser");
  WeightMap w = g.weights();
  Denoiser den(config_of(g), w);
  w.finish();
  Denoiser::Workspace ws;
  Mat eps;
  const Mat z = g.in("z"), text = g.in("text");
  den.forward(z, scalar(g, "t"), text, std::nullopt, nullptr, eps, ws);
  expect_close(eps, g, "eps", 1e-5);
  den.forward(z, 0.0, text, std::nullopt, nullptr, eps, ws);
  expect_close(eps, g, "eps_t0", 1e-5);
  std::vector<Mat> res;
  for (int l = 0; l < 3; ++l) res.push_back(g.in("residual." + std::to_string(l)));
  den.forward(z, scalar(g, "t"), text, std::nullopt, &res, eps, ws);
  expect_close(eps, g, "eps_res", 1e-5);
  EXPECT_THROW(den.forward(Mat::Zero(4, 7), 1.0, text, std::nullopt, nullptr, eps, ws), Error);
  EXPECT_THROW(den.forward(z, 1.0, Mat::Zero(1, 11), std::nullopt, nullptr, eps, ws), Error);
  res.pop_back();
  EXPECT_THROW(den.forward(z, 1.0, text, std::nullopt, &res, eps, ws), Error);
}

// One model shared by two threads, each with its own workspace: same results as one thread (exact).
TEST(Models, DenoiserSharedAcrossThreads) {
  Golden g("model_denoiser");
  const Denoiser den(config_of(g), g.weights());
  const Mat z = g.in("z"), text = g.in("text");
  Mat ref;
  Denoiser::Workspace ws0;
  den.forward(z, 499.0, text, std::nullopt, nullptr, ref, ws0);
  Mat out[2];
  auto work = [&](int i) {
    Denoiser::Workspace ws;
    for (int r = 0; r < 50; ++r) den.forward(z, 499.0, text, std::nullopt, nullptr, out[i], ws);
  };
  std::thread a(work, 0), b(work, 1);
  a.join();
  b.join();
  EXPECT_EQ(out[0], ref);
  EXPECT_EQ(out[1], ref);
}

// ============================================================================================ ControlNet

// The LCM backbone (guidance embedded through a random cond_proj): tol 1e-5; guidance is required.
TEST(GoldenModels, DenoiserWithGuidance) {
  Golden g("model_controlnet");
  const Config cfg = config_of(g).sub("denoiser");
  WeightMap w(g.z.with_prefix("b."));
  Denoiser den(cfg, w);
  w.finish();
  Denoiser::Workspace ws;
  Mat eps;
  den.forward(g.in("z"), scalar(g, "t"), g.in("text"), scalar(g, "w"), nullptr, eps, ws);
  expect_close(eps, g, "eps_plain", 1e-5);
  EXPECT_THROW(den.forward(g.in("z"), scalar(g, "t"), g.in("text"), std::nullopt, nullptr, eps, ws), Error);
}

// Phase encoder alone (convs + adaptive pooling + proj): tol 1e-5.
TEST(GoldenModels, PhaseEncoder) {
  Golden g("model_controlnet");
  PhaseEncoder pe(config_of(g).sub("phase_encoder"), g.weights().scope("phase_encoder."));
  PhaseEncoder::Workspace ws;
  Mat out;
  pe.forward(g.in("phase"), out, ws);
  expect_close(out, g, "g", 1e-5);
  EXPECT_THROW(pe.forward(Mat::Zero(5, 19), out, ws), Error);
}

// Heap allocations of a warm controlled prediction (control embedding, residuals, backbone with residuals).
static long warm_controlled_mallocs(const PhaseControlNet& cn, const Denoiser& den, const Mat& phase, const Mat& z,
                                    const Mat& text, double t, double gw, double strength) {
  PhaseControlNet::Workspace ws;
  Denoiser::Workspace dws;
  Mat control, eps;
  std::vector<Mat> res;
  auto run = [&] {
    cn.control_embedding(phase, control, ws);
    cn.residuals(z, t, text, control, gw, strength, res, ws);
    den.forward(z, t, text, gw, &res, eps, dws);
  };
  run();
  return count_mallocs(run);
}

// frames_per_token 4 (n_latent 4): control of 11 frames has 3 tokens, of 3 frames 1, of 16 frames 4; residuals
// [5, d] for a 3-token z; the LCM backbone on 3 and 1 tokens (fewer than n_latent), plain and controlled: tol 1e-5.
TEST(GoldenModels, PhaseControlNetFramesPerToken) {
  Golden g("model_controlnet_fpt");
  WeightMap w = g.weights();
  PhaseControlNet cn(config_of(g), w);
  w.finish();
  WeightMap bw(g.z.with_prefix("b."));
  Denoiser den(config_of(g).sub("denoiser"), bw);
  bw.finish();
  EXPECT_EQ(cn.phase_encoder().tokens_for(11), 3);
  PhaseControlNet::Workspace ws;
  Denoiser::Workspace dws;
  Mat control, eps, gpe;
  PhaseEncoder::Workspace pws;
  cn.phase_encoder().forward(g.in("phase"), gpe, pws);
  expect_close(gpe, g, "g", 1e-5);
  for (const std::string suffix : {"_short", "_max", ""}) {
    cn.control_embedding(g.in("phase" + suffix), control, ws);
    expect_close(control, g, "control" + suffix, 1e-5);
  }
  const Mat z = g.in("z"), text = g.in("text");
  ASSERT_EQ(z.rows(), 3);
  std::vector<Mat> res;
  const double t = scalar(g, "t"), gw = scalar(g, "w"), strength = scalar(g, "strength");
  cn.residuals(z, t, text, control, gw, strength, res, ws);
  ASSERT_EQ(res.size(), 3u);
  for (int l = 0; l < 3; ++l) {
    EXPECT_EQ(res[l].rows(), 5);
    expect_close(res[l], g, "residual." + std::to_string(l), 1e-5);
  }
  den.forward(z, t, text, gw, &res, eps, dws);
  expect_close(eps, g, "eps_controlled", 1e-5);
  den.forward(z, t, text, gw, nullptr, eps, dws);
  expect_close(eps, g, "eps_plain", 1e-5);
  den.forward(z.topRows(1), t, text, gw, nullptr, eps, dws);
  expect_close(eps, g, "eps_plain_1", 1e-5);
  EXPECT_THROW(den.forward(Mat::Zero(5, 8), t, text, gw, nullptr, eps, dws), Error);   // n_latent is 4
  EXPECT_THROW(den.forward(z.topRows(2), t, text, gw, &res, eps, dws), Error);         // residuals are [5, d]
  EXPECT_THROW(cn.residuals(z.topRows(2), t, text, control, gw, strength, res, ws), Error);  // control [3, 8]

  if (kCountMallocs) {
    EXPECT_EQ(warm_controlled_mallocs(cn, den, g.in("phase"), z, text, t, gw, strength), 0);  // 3 tokens
  }
}

// The classifier-free-guidance pair as one pass (Denoiser::forward with a batch of texts, the ControlNet's
// residuals for it): each sequence equals its own single-text call, with and without control, at full and
// fewer latent tokens, on 1 and 2 threads; no allocation once warm; a text batch with no rows is refused.
TEST(Models, DenoiserBatchOfTexts) {
  Golden g("model_controlnet_fpt");
  const PhaseControlNet cn(config_of(g), g.weights());
  const Denoiser den(config_of(g).sub("denoiser"), WeightMap(g.z.with_prefix("b.")));
  PhaseControlNet::Workspace ws;
  Denoiser::Workspace dws;
  const Mat text = g.in("text");
  Mat pair(2, text.cols());
  pair.row(0) = text;
  pair.row(1).setZero();
  const Mat zero_text = pair.bottomRows(1);
  const double t = scalar(g, "t"), gw = scalar(g, "w"), strength = scalar(g, "strength");
  const int saved = omp_get_max_threads();
  for (const int threads : {1, 2}) {
    omp_set_num_threads(threads);
    for (const Eigen::Index n : {Eigen::Index(3), Eigen::Index(1)}) {
      const Mat z = g.in("z").topRows(n);
      Mat control;
      cn.control_embedding(g.in("phase").topRows(4 * n - 1), control, ws);
      ASSERT_EQ(control.rows(), n);
      for (const bool controlled : {false, true}) {
        std::vector<Mat> res_c, res_u, res_pair;
        if (controlled) {
          cn.residuals(z, t, text, control, gw, strength, res_c, ws);
          cn.residuals(z, t, zero_text, control, gw, strength, res_u, ws);
          cn.residuals(z, t, pair, control, gw, strength, res_pair, ws);
          for (size_t l = 0; l < res_pair.size(); ++l) {
            ASSERT_EQ(res_pair[l].rows(), 2 * (n + 2));
            EXPECT_LE((res_pair[l].topRows(n + 2) - res_c[l]).cwiseAbs().maxCoeff(), 1e-6f) << "block " << l;
            EXPECT_LE((res_pair[l].bottomRows(n + 2) - res_u[l]).cwiseAbs().maxCoeff(), 1e-6f) << "block " << l;
          }
        }
        Mat eps_c, eps_u, eps_pair;
        den.forward(z, t, text, gw, controlled ? &res_c : nullptr, eps_c, dws);
        den.forward(z, t, zero_text, gw, controlled ? &res_u : nullptr, eps_u, dws);
        den.forward(z, t, pair, gw, controlled ? &res_pair : nullptr, eps_pair, dws);
        ASSERT_EQ(eps_pair.rows(), 2 * n);
        const float dc = (eps_pair.topRows(n) - eps_c).cwiseAbs().maxCoeff();
        const float du = (eps_pair.bottomRows(n) - eps_u).cwiseAbs().maxCoeff();
        std::printf("[ pair   ] threads %d, %ld tokens, control %d: max |pair - single| %.3g / %.3g\n", threads,
                    static_cast<long>(n), controlled ? 1 : 0, dc, du);
        EXPECT_LE(dc, 1e-6f);
        EXPECT_LE(du, 1e-6f);
        EXPECT_GT((eps_c - eps_u).cwiseAbs().maxCoeff(), 1e-3f);  // the two branches differ: rows not swapped/shared
      }
    }
  }
  omp_set_num_threads(saved);
  const Mat z = g.in("z");
  Mat eps;
  EXPECT_THROW(den.forward(z, t, Mat(0, text.cols()), gw, nullptr, eps, dws), Error);
  std::vector<Mat> res;
  Mat control;
  cn.control_embedding(g.in("phase"), control, ws);
  cn.residuals(z, t, text, control, gw, strength, res, ws);
  EXPECT_THROW(den.forward(z, t, pair, gw, &res, eps, dws), Error);  // residuals of one sequence for two
  if (kCountMallocs) {
    den.forward(z, t, pair, gw, nullptr, eps, dws);
    EXPECT_EQ(count_mallocs([&] { den.forward(z, t, pair, gw, nullptr, eps, dws); }), 0);
  }
}

// torch.adaptive_avg_pool1d bins, including T < n (repeated rows) and T not a multiple of n (exact sums).
TEST(Models, AdaptivePoolBins) {
  Mat x(5, 1);
  x << 1, 2, 3, 4, 5;
  Mat y;
  adaptive_avg_pool_rows(x, 3, y);  // bins [0,2) [1,4) [3,5)
  EXPECT_FLOAT_EQ(y(0, 0), 1.5f);
  EXPECT_FLOAT_EQ(y(1, 0), 3.0f);
  EXPECT_FLOAT_EQ(y(2, 0), 4.5f);
  adaptive_avg_pool_rows(x.topRows(2), 4, y);  // bins [0,1) [0,1) [1,2) [1,2)
  EXPECT_FLOAT_EQ(y(0, 0), 1.0f);
  EXPECT_FLOAT_EQ(y(1, 0), 1.0f);
  EXPECT_FLOAT_EQ(y(2, 0), 2.0f);
  EXPECT_FLOAT_EQ(y(3, 0), 2.0f);
}

// Control embedding, residuals (strength 0.75) and the controlled backbone prediction: tol 1e-5.
TEST(GoldenModels, PhaseControlNet) {
  Golden g("model_controlnet");
  WeightMap w = g.weights();
  PhaseControlNet cn(config_of(g), w);
  w.finish();
  const Config dcfg = config_of(g).sub("denoiser");
  Denoiser den(dcfg, WeightMap(g.z.with_prefix("b.")));
  PhaseControlNet::Workspace ws;
  Denoiser::Workspace dws;
  Mat control, control_short, eps;
  cn.control_embedding(g.in("phase"), control, ws);
  expect_close(control, g, "control", 1e-5);
  cn.control_embedding(g.in("phase_short"), control_short, ws);
  expect_close(control_short, g, "control_short", 1e-5);
  cn.control_embedding(g.in("phase"), control, ws);
  std::vector<Mat> res;
  const double t = scalar(g, "t"), gw = scalar(g, "w"), strength = scalar(g, "strength");
  for (int rep = 0; rep < 2; ++rep) {
    cn.residuals(g.in("z"), t, g.in("text"), control, gw, strength, res, ws);
    ASSERT_EQ(res.size(), 3u);
    for (int l = 0; l < 3; ++l) expect_close(res[l], g, "residual." + std::to_string(l), 1e-5);
  }
  den.forward(g.in("z"), t, g.in("text"), gw, &res, eps, dws);
  expect_close(eps, g, "eps_controlled", 1e-5);
  EXPECT_THROW(cn.residuals(g.in("z"), t, g.in("text"), control, std::nullopt, strength, res, ws), Error);
  EXPECT_THROW(cn.residuals(g.in("z"), t, g.in("text"), Mat::Zero(3, 8), gw, strength, res, ws), Error);

  // No allocation once the workspaces are warm.
  if (kCountMallocs) {
    EXPECT_EQ(warm_controlled_mallocs(cn, den, g.in("phase"), g.in("z"), g.in("text"), t, gw, strength), 0);
  }
}

// Zero-initialised projections (cond_mlp_3, controlnet_blocks: the state before training): control embedding
// and residuals exactly 0, and the backbone's prediction with them bit-identical to the plain prediction.
TEST(Models, ZeroInitControlNetIsIdentity) {
  Golden g("model_controlnet");
  WeightMap w = edited_weights(g, "w.", [](std::map<std::string, NpyArray>& a) {
    for (auto& kv : a)
      if (kv.first.rfind("controlnet_blocks.", 0) == 0 || kv.first.rfind("cond_mlp_3.", 0) == 0)
        std::fill(kv.second.raw.begin(), kv.second.raw.end(), 0);
  });
  PhaseControlNet cn(config_of(g), w);
  Denoiser den(config_of(g).sub("denoiser"), WeightMap(g.z.with_prefix("b.")));
  PhaseControlNet::Workspace ws;
  Denoiser::Workspace dws;
  Mat control, plain, controlled;
  cn.control_embedding(g.in("phase"), control, ws);
  EXPECT_EQ(control.cwiseAbs().maxCoeff(), 0.0f);
  std::vector<Mat> res;
  cn.residuals(g.in("z"), 699.0, g.in("text"), control, 5.5, 1.0, res, ws);
  for (const Mat& r : res) EXPECT_EQ(r.cwiseAbs().maxCoeff(), 0.0f);
  den.forward(g.in("z"), 699.0, g.in("text"), 5.5, nullptr, plain, dws);
  den.forward(g.in("z"), 699.0, g.in("text"), 5.5, &res, controlled, dws);
  EXPECT_TRUE(plain == controlled) << "max diff " << (plain - controlled).cwiseAbs().maxCoeff();
}

// ============================================================================================ PhaseExtractor

namespace {
phase::PhaseParams reference_params(const Golden& g, const std::string& suffix) {
  phase::PhaseParams p;
  p.n_parts = 5;
  p.n_channels = 2;
  p.A = g.out("A" + suffix).tensor().mat();
  p.F = g.out("F" + suffix).tensor().mat();
  p.S = g.out("S" + suffix).tensor().mat();
  p.B = g.out("B" + suffix).tensor().mat();
  return p;
}

/// S is a phase in cycles: compare modulo 1 (atan2's branch cut at +-0.5 may flip with rounding).
void expect_phase_close(const Mat& s, const Golden& g, const std::string& name, double tol) {
  const auto ref = g.out(name).values<double>();
  ASSERT_EQ(static_cast<size_t>(s.size()), ref.size());
  double e = 0;
  for (size_t i = 0; i < ref.size(); ++i) {
    double d = double(s.data()[i]) - ref[i];
    d -= std::floor(d + 0.5);
    e = std::max(e, std::abs(d));
  }
  std::printf("[ golden ] %-28s max |wrapped err| = %.3g (tol %.3g)\n", name.c_str(), e, tol);
  EXPECT_LE(e, tol) << name;
}
}  // namespace

// A, B, F (a power-weighted mean frequency in Hz, up to fps/2 = 10): tol 1e-5; S (cycles, compared modulo 1):
// tol 1e-5 absolute. model_phase_extractor: window 41 (the shipped one) over 30 frames and over 3 frames
// (T < N: edge replication fills most of every window); model_phase_extractor_nonorm: norm "none" (no
// LayerNorms, no enc_norm1 / dec_norm1 tensors), window 11; model_phase_extractor_rootrel: the same with the
// root-relative input. Then the PAE decoder on the reference parameters
// of frame 5: curves and reconstruction tol 1e-5.
static void check_phase_extractor_golden(const char* name) {
  SCOPED_TRACE(name);
  Golden g(name);
  WeightMap w = g.weights();
  PhaseExtractor ext(config_of(g), w);
  w.finish();
  PhaseExtractor::Workspace ws;
  phase::PhaseParams p;
  for (const std::string suffix : {"", "_short"}) {
    ext.extract(g.in("feats" + suffix), p, ws);
    p.validate();
    expect_close(p.A, g, "A" + suffix, 1e-5);
    expect_close(p.F, g, "F" + suffix, 1e-5);
    expect_close(p.B, g, "B" + suffix, 1e-5);
    expect_phase_close(p.S, g, "S" + suffix, 1e-5);
  }
  EXPECT_THROW(ext.extract(Mat::Zero(10, 19), p, ws), Error);  // trunk uses feature 19
  EXPECT_THROW(ext.extract(Mat::Zero(0, 20), p, ws), Error);

  const phase::PhaseParams ref = reference_params(g, "");
  Mat y, curves;
  for (int part = 0; part < 5; ++part) {
    ext.decode(part, ref, 5, y, curves, ws);
    expect_close(curves, g, "curves." + phase_parts()[part], 1e-5);
    expect_close(y, g, "decode." + phase_parts()[part], 1e-5);
  }
  EXPECT_THROW(ext.decode(5, ref, 5, y, curves, ws), Error);
  EXPECT_THROW(ext.decode(0, ref, 30, y, curves, ws), Error);
}

TEST(GoldenModels, PhaseExtractor) { check_phase_extractor_golden("model_phase_extractor"); }
TEST(GoldenModels, PhaseExtractorNoNorm) { check_phase_extractor_golden("model_phase_extractor_nonorm"); }
// Root-relative input (config root_relative: features 16-18; tensors ref_scale_<part>, ref_offset_<part>).
TEST(GoldenModels, PhaseExtractorRootRelative) { check_phase_extractor_golden("model_phase_extractor_rootrel"); }

// norm: "none" has no norm tensors ("layer" on such weights names the missing one), other values are errors.
TEST(Models, PhaseExtractorNormConfig) {
  Golden g("model_phase_extractor_nonorm");
  nlohmann::json j = config_of(g).json();
  j["pae"]["norm"] = "layer";
  try {
    PhaseExtractor ext(Config(j, "model.json", "components.phase_extractor.config"), g.weights());
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("enc_norm1.weight"), std::string::npos) << e.what();
  }
  j["pae"]["norm"] = "batch";
  try {
    PhaseExtractor ext(Config(j, "model.json", "components.phase_extractor.config"), g.weights());
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("pae.norm: must be 'layer' or 'none', got 'batch'"), std::string::npos)
        << e.what();
  }
}

// root_relative needs the root's 3 features and the ref_* tensors; without the key those tensors are unknown.
TEST(Models, PhaseExtractorRootRelativeConfig) {
  Golden g("model_phase_extractor_rootrel");
  nlohmann::json j = config_of(g).json();
  auto error_of = [&](const nlohmann::json& cfg) {
    return test::error_message([&] {
      WeightMap w = g.weights();
      PhaseExtractor ext(Config(cfg, "model.json", "components.phase_extractor.config"), w);
      w.finish();
    });
  };
  j["root_relative"] = {16, 17};
  EXPECT_NE(error_of(j).find("root_relative: expected the root's 3 velocity features, got 2"), std::string::npos)
      << error_of(j);
  j["root_relative"] = {16, 17, -1};
  EXPECT_NE(error_of(j).find("root_relative: negative feature index -1"), std::string::npos) << error_of(j);
  j["root_relative"] = {16, 17, 25};  // beyond the features given to extract()
  PhaseExtractor ext(Config(j, "model.json", "components.phase_extractor.config"), g.weights());
  PhaseExtractor::Workspace ws;
  phase::PhaseParams p;
  EXPECT_THROW(ext.extract(Mat::Zero(10, 20), p, ws), Error);
  j.erase("root_relative");
  EXPECT_NE(error_of(j).find("ref_scale_left_up"), std::string::npos) << error_of(j);
}

// Threads only split the frames: identical results for 1 and 2 threads; no allocation once warm.
TEST(Models, PhaseExtractorThreadsAndAllocations) {
  Golden g("model_phase_extractor");
  PhaseExtractor ext(config_of(g), g.weights());
  PhaseExtractor::Workspace ws;
  phase::PhaseParams p1, p2;
  const Mat feats = g.in("feats");
#ifdef _OPENMP
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  ext.extract(feats, p1, ws);
  omp_set_num_threads(2);
  ext.extract(feats, p2, ws);
  omp_set_num_threads(saved);
#else
  ext.extract(feats, p1, ws);
  ext.extract(feats, p2, ws);
#endif
  EXPECT_TRUE(p1.A == p2.A && p1.F == p2.F && p1.S == p2.S && p1.B == p2.B);
  ext.extract(feats, p2, ws);
  if (kCountMallocs) {
    EXPECT_EQ(count_mallocs([&] { ext.extract(feats, p2, ws); }), 0);
  }
}

// ============================================================================================ shipped size

namespace {
using Clock = std::chrono::steady_clock;
template <class F>
double best_ms(F&& f, int reps) {
  f();
  const long allocs = count_mallocs(f);
  if (allocs) std::printf("[ timing ] (%ld heap allocations in a warm call)\n", allocs);
  double best = 1e30;
  for (int r = 0; r < reps; ++r) {
    const auto a = Clock::now();
    f();
    best = std::min(best, std::chrono::duration<double, std::milli>(Clock::now() - a).count());
  }
  return best;
}
}  // namespace

// Every component builds at the shipped size (tools/bpc_ref/configs/shipped.json) from synthetic weights, runs,
// and prints the time of one forward (best of a few; no assertion on time).
TEST(Models, ShippedSizeTimings) {
  const nlohmann::json vae_cfg = {{"nfeats", 257}, {"d_model", 64}, {"n_heads", 4}, {"ff_size", 128},
                                  {"n_layers", 5}, {"n_latent", 49}, {"latent_dim", 16}, {"max_frames", 196},
                                  {"time_aligned", true}, {"frames_per_token", 4}};
  const nlohmann::json text_cfg = {{"vocab_size", 600}, {"d_model", 64}, {"n_heads", 4}, {"ff_size", 128},
                                   {"n_layers", 3}, {"max_words", 24}, {"text_dim", 64}};
  nlohmann::json den_cfg = {{"n_latent", 49}, {"latent_dim", 16}, {"d_model", 96}, {"n_heads", 4},
                            {"ff_size", 192}, {"n_layers", 9}, {"text_dim", 64}, {"time_dim", 96},
                            {"guidance_dim", 96}};
  const nlohmann::json cn_cfg = {{"denoiser", den_cfg}, {"cond_hidden", 96},
                                 {"phase_encoder", {{"phase_dim", 20}, {"channels", {64, 64}}, {"kernel", 3},
                                                    {"n_latent", 49}, {"latent_dim", 16}}}};
  nlohmann::json parts;
  const int sizes[5] = {12, 12, 12, 12, 15};
  int at = 193;
  for (int p = 0; p < 5; ++p) {
    std::vector<int> idx;
    for (int c = 0; c < sizes[p]; ++c) idx.push_back(at++ % 257);
    parts[phase_parts()[p]] = idx;
  }
  const nlohmann::json pe_cfg = {{"parts", parts}, {"with_offset", false},
                                 {"pae", {{"hidden", 16}, {"channels", 2}, {"window", 41}, {"fps", 20}}}};
  auto cfg = [](const nlohmann::json& j) { return Config(j, "shipped-size"); };

  const MotionVAE vae(cfg(vae_cfg), WeightMap::synthetic(1));
  const TextEncoder te(cfg(text_cfg), WeightMap::synthetic(2));
  const Denoiser den(cfg(den_cfg), WeightMap::synthetic(3));
  const PhaseControlNet cn(cfg(cn_cfg), WeightMap::synthetic(4));
  const PhaseExtractor ext(cfg(pe_cfg), WeightMap::synthetic(5));

  const int T = 196;
  const Mat feats = Mat::Random(T, 257), z = Mat::Random(vae_cfg["n_latent"].get<int>(), vae_cfg["latent_dim"].get<int>()), text = Mat::Random(1, 64), P = Mat::Random(T, 20);
  MotionVAE::Workspace vws;
  TextEncoder::Workspace tws;
  Denoiser::Workspace dws;
  PhaseControlNet::Workspace cws;
  PhaseExtractor::Workspace pws;
  Mat mu, logvar, y, emb, eps, control;
  std::vector<Mat> res;
  phase::PhaseParams params;
  const std::vector<std::int64_t> ids = {5, 17, 33, 2, 90, 11, 7};
  const int threads =
#ifdef _OPENMP
      omp_get_max_threads();
#else
      1;
#endif
  std::printf("[ timing ] shipped size, %d OpenMP thread(s), T = %d frames\n", threads, T);
  std::printf("[ timing ] VAE encode             %8.3f ms\n", best_ms([&] { vae.encode(feats, mu, logvar, vws); }, 10));
  std::printf("[ timing ] VAE decode             %8.3f ms\n", best_ms([&] { vae.decode(z, T, y, vws); }, 10));
  std::printf("[ timing ] text encoder (7 words) %8.3f ms\n", best_ms([&] { te.forward(ids, emb, tws); }, 20));
  std::printf("[ timing ] denoiser               %8.3f ms\n",
              best_ms([&] { den.forward(z, 799.0, text, 7.5, nullptr, eps, dws); }, 20));
  std::printf("[ timing ] controlnet embedding   %8.3f ms\n", best_ms([&] { cn.control_embedding(P, control, cws); }, 20));
  std::printf("[ timing ] controlnet residuals   %8.3f ms\n",
              best_ms([&] { cn.residuals(z, 799.0, text, control, 7.5, 1.0, res, cws); }, 20));
  std::printf("[ timing ] denoiser + residuals   %8.3f ms\n",
              best_ms([&] { den.forward(z, 799.0, text, 7.5, &res, eps, dws); }, 20));
  std::printf("[ timing ] phase extractor        %8.3f ms\n", best_ms([&] { ext.extract(feats, params, pws); }, 10));
  EXPECT_EQ(y.rows(), T);
  EXPECT_EQ(params.n_frames(), T);
  EXPECT_TRUE(params.A.allFinite() && params.F.allFinite() && params.S.allFinite() && params.B.allFinite());
  EXPECT_TRUE(eps.allFinite() && mu.allFinite() && emb.allFinite());
}
