// The generation pipeline (include/bpc/pipeline.hpp) end to end on data/test_model against
// data/golden/e2e_*.npz (tools/bpc_ref/golden_e2e.py: pipeline.py in float64 on the same tiny random model).
//
// Tolerances are per element |got - ref| <= tol * (1 + |ref|). The C++ runs in float32, the reference in
// float64: a single component agrees to ~1e-6, a whole pipeline (text encoder -> several denoiser calls with
// CFG -> VAE decoder) accumulates rounding through every step, so the end-to-end tolerance is 1e-4 (measured
// values are printed: typically a few 1e-6 to 1e-5). The edit round trip also goes through the phase
// extractor on the C++-generated motion, so it gets 1e-3.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <fstream>
#include <limits>
#include <thread>

#include <sys/stat.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "bpc/core/npz.hpp"
#include "bpc/pipeline.hpp"
#include "bpc/skeleton/all.hpp"
#include "golden.hpp"
#include "malloc_count.hpp"
#include "npz_builder.hpp"

using namespace bpc;
using bpc::test::data_path;
using bpc::test::expect_close;
using bpc::test::expect_close_cyclic;
using bpc::test::Golden;

using bpc::test::g_counting;
using bpc::test::g_mallocs;

namespace {

constexpr double kTolEmbed = 1e-5;
constexpr double kTolE2E = 1e-4;
constexpr double kTolRoundTrip = 1e-3;

const char* kText = "a person waves with the right hand";

const Model& test_model() {
  static const Model m = Model::load(data_path("test_model"));
  return m;
}

std::string read_edits(const Golden& g) {
  std::string s;
  for (auto v : g.z.at("in.edits").values<std::int64_t>()) s += static_cast<char>(v);
  return s;
}

std::vector<std::string> split_lines(const std::string& s) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : s) {
    if (c == '\n') out.push_back(cur), cur.clear();
    else cur += c;
  }
  if (!cur.empty()) out.push_back(cur);
  return out;
}

GenerateParams params(SamplerKind k, int steps, int frames = 8, std::uint64_t seed = 7) {
  GenerateParams p;
  p.text = kText;
  p.n_frames = frames;
  p.seed = seed;
  p.sampler = k;
  p.steps = steps;
  return p;
}

// Expects `fn` to throw bpc::Error whose message contains `part`.
template <class F>
void expect_error(F&& fn, const std::string& part) {
  try {
    fn();
    ADD_FAILURE() << "expected an error containing '" << part << "'";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << "message: " << e.what();
  }
}

// A scratch copy of data/test_model whose model.json `edit` may change.
std::string model_copy(const std::string& tag, const std::function<void(nlohmann::json&)>& edit) {
  namespace fs = std::filesystem;
  const fs::path dst = fs::temp_directory_path() / ("bpc_test_model_" + tag + "_" + std::to_string(::getpid()));
  fs::remove_all(dst);
  fs::copy(data_path("test_model"), dst, fs::copy_options::recursive);
  nlohmann::json j = nlohmann::json::parse(std::ifstream(dst / "model.json"));
  edit(j);
  std::ofstream(dst / "model.json") << j.dump(1);
  return dst.string();
}

}  // namespace

TEST(Pipeline, LoadsTheTestModel) {
  const Model& m = test_model();
  EXPECT_EQ(m.format_version(), 1);
  EXPECT_EQ(m.components().size(), 8u);
  EXPECT_EQ(m.n_features(), 257);
  EXPECT_EQ(m.n_joints(), 21);
  EXPECT_EQ(m.max_frames(), 64);
  EXPECT_TRUE(m.has_sampler(SamplerKind::LCM) && m.has_sampler(SamplerKind::DDIM) && m.has_sampler(SamplerKind::Flow));
  EXPECT_TRUE(m.has_control(SamplerKind::LCM) && m.has_control(SamplerKind::Flow));
  EXPECT_FALSE(m.has_control(SamplerKind::DDIM));
  EXPECT_TRUE(m.has_phase_extractor());
  EXPECT_EQ(m.phase_channels(), 2);
  EXPECT_EQ(m.manifold_width(), 20);
  std::int64_t params = 0;
  for (const auto& c : m.components()) {
    EXPECT_TRUE(c.used) << c.name;
    EXPECT_GT(c.tensors, 0) << c.name;
    params += c.parameters;
  }
  EXPECT_GT(params, 10000);
}

TEST(Pipeline, Embeddings) {
  Context ctx(test_model());
  const Golden g("e2e_embed");
  const char* texts[] = {"a person waves with the right hand", "A Person WALKS forward, slowly!",
                         "a person moonwalks around"};
  for (int i = 0; i < 3; ++i) {
    std::vector<std::string> unknown;
    const Mat e = ctx.embed(texts[i], &unknown);
    expect_close(e, g, "emb." + std::to_string(i), kTolEmbed);
    EXPECT_EQ(unknown.size(), i == 2 ? 1u : 0u);
  }
}

TEST(Pipeline, SamplersMatchPython) {
  Context ctx(test_model());
  const Golden g("e2e_samplers");
  for (int steps : {1, 2, 4})
    expect_close(ctx.generate(params(SamplerKind::LCM, steps)).features_norm, g, "lcm" + std::to_string(steps), kTolE2E);
  GenerateParams p = params(SamplerKind::LCM, 2);
  p.guidance = 3.0;
  expect_close(ctx.generate(p).features_norm, g, "lcm2_w3", kTolE2E);
  expect_close(ctx.generate(params(SamplerKind::DDIM, 0)).features_norm, g, "ddim_default", kTolE2E);
  expect_close(ctx.generate(params(SamplerKind::Flow, 0)).features_norm, g, "flow_default", kTolE2E);
  GenerateParams late = params(SamplerKind::Flow, 0);  // late guidance: the steps at t <= 0.5 (2 of 4) at CFG 5
  late.late_guidance = 5.0;
  late.late_guidance_t = 0.5;
  const Mat late_out = ctx.generate(late).features_norm;
  expect_close(late_out, g, "flow_late", kTolE2E);
  EXPECT_GT((late_out - ctx.generate(params(SamplerKind::Flow, 0)).features_norm).cwiseAbs().maxCoeff(), 1e-3f);
  late.late_guidance_t = 0.0;  // off: the plain sampler, bit for bit
  EXPECT_EQ(ctx.generate(late).features_norm, ctx.generate(params(SamplerKind::Flow, 0)).features_norm);
  // Kinematics of lcm1: joint positions from the unnormalised features (metres), as decoded (the reference is
  // recover_from_ric; the foot lock is tested in test_skeleton.cpp).
  GenerateParams raw = params(SamplerKind::LCM, 1);
  raw.foot_lock = false;
  const Motion& m = ctx.generate(raw);
  expect_close(m.positions, g, "lcm1_positions", kTolE2E);
  EXPECT_EQ(m.rotations.rows(), 8);
  EXPECT_EQ(m.rotations.cols(), 21 * 4);
  for (Eigen::Index t = 0; t < m.rotations.rows(); ++t)
    for (int j = 0; j < 21; ++j) EXPECT_NEAR(m.rotations.row(t).segment(j * 4, 4).norm(), 1.0f, 1e-5f);
  const Mat un = test_model().denormalise(m.features_norm);
  EXPECT_LE((un - m.features).cwiseAbs().maxCoeff(), 1e-5f);
}

TEST(Pipeline, ControlNetMatchesPython) {
  Context ctx(test_model());
  const Golden g("e2e_control");
  GenerateParams p = params(SamplerKind::LCM, 2);
  p.control = g.in("phase");
  p.strength = 1.0;
  expect_close(ctx.generate_features(p).features_norm, g, "lcm2", kTolE2E);
  p = params(SamplerKind::Flow, 3);
  p.guidance = 2.0;
  p.control = g.in("phase");
  p.strength = 0.5;
  expect_close(ctx.generate_features(p).features_norm, g, "flow3_s05", kTolE2E);
}

// Autoguidance (GenerateParams::autoguidance): the flow backbone guided by a weaker backbone of the same shape,
// v = g + w (c - g). A copy of the test model lists a denoiser file as denoiser_flow_guide: the DDPM backbone's
// (as golden_e2e.goldens_autoguidance does in Python), or the flow backbone's own, where c - g is 0 and every
// weight gives the unguided sampler bit for bit.
TEST(Pipeline, AutoguidanceMatchesPython) {
  namespace fs = std::filesystem;
  auto with_guide = [](const char* tag, const char* source) {
    return model_copy(tag, [source](nlohmann::json& j) { j["components"]["denoiser_flow_guide"] = j["components"][source]; });
  };
  const std::string ddpm_guide = with_guide("ag_ddpm", "denoiser_ddpm"), self_guide = with_guide("ag_self", "denoiser_flow");
  {
    const Model model = Model::load(ddpm_guide);
    EXPECT_TRUE(model.has_flow_guide());
    EXPECT_FALSE(test_model().has_flow_guide());
    Context ctx(model);
    const Golden g("e2e_autoguidance");
    GenerateParams p = params(SamplerKind::Flow, 0);
    p.autoguidance = 3.0;
    const Mat ag3 = ctx.generate_features(p).features_norm;
    expect_close(ag3, g, "flow_ag3", kTolE2E);
    GenerateParams cfg1 = params(SamplerKind::Flow, 0);
    cfg1.guidance = 1.0;
    const Mat plain = ctx.generate_features(cfg1).features_norm;
    EXPECT_GT((ag3 - plain).cwiseAbs().maxCoeff(), 1e-3f);  // the guide changes the motion
    p.autoguidance = 1.0;  // w 1: the backbone alone (no guide call), as CFG 1
    EXPECT_EQ(ctx.generate_features(p).features_norm, plain);
    p = params(SamplerKind::Flow, 3);
    p.control = g.in("phase");
    p.strength = 0.5;
    p.autoguidance = 2.0;
    expect_close(ctx.generate_features(p).features_norm, g, "flow3_ag2_control", kTolE2E);
  }
  {
    Context ctx(Model::load(self_guide));
    GenerateParams cfg1 = params(SamplerKind::Flow, 0);
    cfg1.guidance = 1.0;
    GenerateParams p = params(SamplerKind::Flow, 0);
    p.autoguidance = 4.0;
    EXPECT_EQ(ctx.generate_features(p).features_norm, ctx.generate_features(cfg1).features_norm);
  }
  fs::remove_all(ddpm_guide);
  fs::remove_all(self_guide);
}

TEST(Pipeline, AutoguidanceErrors) {
  namespace fs = std::filesystem;
  Context plain(test_model());
  GenerateParams p = params(SamplerKind::Flow, 0);
  p.autoguidance = 2.0;
  expect_error([&] { plain.generate(p); }, "autoguidance 2: the model has no guide backbone (component denoiser_flow_guide)");
  p.autoguidance = 0.0;  // off: CFG, the model without a guide is fine
  EXPECT_EQ(plain.generate(p).features_norm, plain.generate(params(SamplerKind::Flow, 0)).features_norm);
  const std::string d = model_copy("ag_err", [](nlohmann::json& j) {
    j["components"]["denoiser_flow_guide"] = j["components"]["denoiser_flow"];
    j["sampling"]["flow_autoguidance"] = 2.5;
  });
  Context ctx(Model::load(d));
  EXPECT_EQ(ctx.model().defaults().flow_autoguidance, 2.5);
  p = params(SamplerKind::Flow, 0);
  p.guidance = 3.0;  // an explicit CFG scale while the model's default autoguidance is on
  expect_error([&] { ctx.generate(p); }, "autoguidance 2.5 replaces classifier-free guidance in the flow sampler: give "
                                        "autoguidance 0 to use guidance or late guidance");
  p.autoguidance = 0.0;
  EXPECT_NO_THROW(ctx.generate(p));
  p = params(SamplerKind::Flow, 0);
  p.late_guidance_t = 0.5;
  expect_error([&] { ctx.generate(p); }, "replaces classifier-free guidance");
  p = params(SamplerKind::LCM, 1);
  EXPECT_NO_THROW(ctx.generate(p));  // the default applies to flow only
  p.autoguidance = 2.0;
  expect_error([&] { ctx.generate(p); }, "autoguidance is a flow sampler setting (sampler lcm)");
  p = params(SamplerKind::Flow, 0);
  for (double bad : {-1.0, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    p.autoguidance = bad;
    expect_error([&] { ctx.generate(p); }, "autoguidance must be finite and >= 0 (0 = off)");
  }
  fs::remove_all(d);
  for (const auto& c : std::vector<std::pair<std::function<void(nlohmann::json&)>, std::string>>{
           {[](nlohmann::json& j) { j["sampling"]["flow_autoguidance"] = 2.0; },
            "sampling.flow_autoguidance is 2 but the model has no guide backbone (component denoiser_flow_guide)"},
           {[](nlohmann::json& j) {
              j["components"]["denoiser_flow_guide"] = j["components"]["denoiser_flow"];
              j["sampling"]["flow_autoguidance"] = -1.0;
            },
            "sampling.flow_autoguidance must be finite and >= 0, got -1"},
           {[](nlohmann::json& j) { j["components"]["denoiser_flow_guide"] = j["components"]["denoiser_lcm"]; },
            "denoiser_flow_guide must not embed the guidance scale"}}) {
    const std::string bad = model_copy("ag_load", c.first);
    expect_error([&] { Model::load(bad); }, c.second);
    fs::remove_all(bad);
  }
}

TEST(Pipeline, EditRoundTripMatchesPython) {
  const Model& model = test_model();
  Context ctx(model);
  const Golden g("e2e_phase");
  GenerateParams p = params(SamplerKind::LCM, 2, 16, 11);
  const Motion& x = ctx.generate(p);
  expect_close(x.features_norm, g, "x", kTolE2E);
  const phase::PhaseParams ph = ctx.extract_phase();
  expect_close(ph.A, g, "A", kTolRoundTrip);
  expect_close(ph.F, g, "F", kTolRoundTrip);
  expect_close(ph.B, g, "B", kTolRoundTrip);
  expect_close_cyclic(ph.S, g, "S", kTolRoundTrip);
  const auto edits = split_lines(read_edits(g));
  ASSERT_EQ(edits.size(), 3u);
  const phase::PhaseParams ed = model.edit_params(ph, edits);
  expect_close(ed.A, g, "edited_A", kTolRoundTrip);
  expect_close(ed.F, g, "edited_F", kTolRoundTrip);
  p.control = model.apply_edits(ph, edits);
  expect_close(p.control, g, "manifold", kTolRoundTrip);
  expect_close(ctx.generate(p).features_norm, g, "x2", kTolRoundTrip);
}

TEST(Pipeline, ZeroStrengthControlEqualsNoControl) {
  Context ctx(test_model());
  const Golden g("e2e_control");
  for (SamplerKind k : {SamplerKind::LCM, SamplerKind::Flow}) {
    GenerateParams p = params(k, k == SamplerKind::LCM ? 2 : 3);
    const Mat plain = ctx.generate_features(p).features_norm;
    p.control = g.in("phase");
    p.strength = 0.0;
    const Mat zero = ctx.generate_features(p).features_norm;
    EXPECT_EQ((plain - zero).cwiseAbs().maxCoeff(), 0.0f) << sampler_kind_name(k);
    p.strength = 1.0;
    EXPECT_GT((plain - ctx.generate_features(p).features_norm).cwiseAbs().maxCoeff(), 1e-3f) << sampler_kind_name(k);
  }
}

TEST(Pipeline, InitialNoiseOverridesTheSeed) {
  Context ctx(test_model());
  GenerateParams p = params(SamplerKind::LCM, 1);
  const Mat a = ctx.generate_features(p).features_norm;
  Rng rng(7);
  p.initial_noise = rng.normal_mat(test_model().n_latent(), test_model().latent_dim());
  p.seed = 99;  // only z_T matters for 1-step LCM
  EXPECT_EQ((a - ctx.generate_features(p).features_norm).cwiseAbs().maxCoeff(), 0.0f);
}

TEST(Pipeline, TwoThreadsMatchSerial) {
  const Model& model = test_model();
  const Golden g("e2e_control");
  std::vector<GenerateParams> jobs = {params(SamplerKind::LCM, 4), params(SamplerKind::Flow, 3, 12, 3),
                                      params(SamplerKind::DDIM, 3, 10, 5), params(SamplerKind::LCM, 2)};
  jobs[3].control = g.in("phase");
  std::vector<Mat> serial, serial_amp;
  {
    Context ctx(model);
    for (const auto& p : jobs) {
      serial.push_back(ctx.generate(p).features);
      serial_amp.push_back(ctx.extract_phase().A);
    }
  }
  std::vector<Mat> got[2], got_amp[2];
  auto run = [&](int id) {
    Context ctx(model);
    for (int rep = 0; rep < 3; ++rep)
      for (const auto& p : jobs) {
        got[id].push_back(ctx.generate(p).features);
        got_amp[id].push_back(ctx.extract_phase().A);
      }
  };
  std::thread t0(run, 0), t1(run, 1);
  t0.join();
  t1.join();
  for (int id = 0; id < 2; ++id) {
    ASSERT_EQ(got[id].size(), 3 * jobs.size());
    for (size_t i = 0; i < got[id].size(); ++i) {
      EXPECT_EQ((got[id][i] - serial[i % jobs.size()]).cwiseAbs().maxCoeff(), 0.0f) << "thread " << id << " job " << i;
      EXPECT_EQ((got_amp[id][i] - serial_amp[i % jobs.size()]).cwiseAbs().maxCoeff(), 0.0f) << "thread " << id;
    }
  }
}

TEST(Pipeline, GenerateFeaturesAllocatesNothingAfterTheFirstCall) {
  if (!bpc::test::kCountMallocs) GTEST_SKIP() << "malloc is the sanitizer's: allocations are not counted";
#ifdef _OPENMP
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);  // Eigen's multi-threaded GEMM allocates; the promise is for 1 thread
#endif
  Context ctx(test_model());
  const Golden g("e2e_control");
  for (SamplerKind k : {SamplerKind::LCM, SamplerKind::DDIM, SamplerKind::Flow}) {
    GenerateParams p = params(k, k == SamplerKind::LCM ? 4 : 3);
    p.embedding = ctx.embed(kText);
    if (k != SamplerKind::DDIM) p.control = g.in("phase");
    ctx.generate_features(p);
    g_mallocs = 0;
    g_counting = true;
    ctx.generate_features(p);
    g_counting = false;
    // DDIM: ddim_sample() builds its timestep list (a std::vector) on every call (sampler/samplers.hpp).
    EXPECT_LE(g_mallocs.load(), k == SamplerKind::DDIM ? 1 : 0) << sampler_kind_name(k);
  }
#ifdef _OPENMP
  omp_set_num_threads(threads);
#endif
}

// ---- the time-invariant latent layout (vae.frames_per_token) ------------------------------------------------

namespace {
// golden_e2e.py fpt_model_json: the test model with vae time_aligned + frames_per_token 16 (n_latent 4 =
// ceil(64 / 16)) and the ControlNets' phase_encoder frames_per_token 16; same tensors, same files.
void fpt_edit(nlohmann::json& j, bool controlnets = true) {
  j["components"]["vae"]["config"]["time_aligned"] = true;
  j["components"]["vae"]["config"]["frames_per_token"] = 16;
  if (controlnets)
    for (const char* c : {"controlnet_lcm", "controlnet_flow"})
      j["components"][c]["config"]["phase_encoder"]["frames_per_token"] = 16;
}

const Model& fpt_model() {
  struct Dir {
    std::string path = model_copy("fpt", [](nlohmann::json& j) { fpt_edit(j); });
    ~Dir() { std::filesystem::remove_all(path); }
  };
  static const Dir dir;
  static const Model m = Model::load(dir.path);
  return m;
}
}  // namespace

// z_T and every LCM re-noising have ceil(T / 16) tokens: 8 frames -> 1 token, 17 -> 2, 33 -> 3 (tol 1e-4).
TEST(Pipeline, FramesPerTokenMatchesPython) {
  const Model& model = fpt_model();
  const Golden g("e2e_fpt");
  EXPECT_EQ(model.frames_per_token(), g.z.at("in.frames_per_token").values<std::int64_t>()[0]);
  EXPECT_EQ(model.n_latent(), 4);
  EXPECT_EQ(model.latent_tokens(1), 1);
  EXPECT_EQ(model.latent_tokens(8), 1);
  EXPECT_EQ(model.latent_tokens(17), 2);
  EXPECT_EQ(model.latent_tokens(33), 3);
  EXPECT_EQ(model.latent_tokens(64), 4);
  EXPECT_EQ(test_model().frames_per_token(), 0);
  EXPECT_EQ(test_model().latent_tokens(8), 4);
  Context ctx(model);
  expect_close(ctx.generate_features(params(SamplerKind::LCM, 2, 8, 7)).features_norm, g, "lcm2_8", kTolE2E);
  GenerateParams p = params(SamplerKind::Flow, 3, 17, 7);
  p.guidance = 2.0;
  p.control = g.in("phase");
  p.strength = 0.5;
  expect_close(ctx.generate_features(p).features_norm, g, "flow3_s05_17", kTolE2E);
  expect_close(ctx.generate_features(params(SamplerKind::DDIM, 0, 33, 5)).features_norm, g, "ddim_33", kTolE2E);
}

TEST(Pipeline, FramesPerTokenInitialNoiseAndAllocations) {
  const Model& model = fpt_model();
  Context ctx(model);
  GenerateParams p = params(SamplerKind::LCM, 1, 20);
  const Mat a = ctx.generate_features(p).features_norm;
  Rng rng(7);
  p.initial_noise = rng.normal_mat(2, model.latent_dim());  // 20 frames: 2 tokens
  p.seed = 99;
  EXPECT_EQ((a - ctx.generate_features(p).features_norm).cwiseAbs().maxCoeff(), 0.0f);
  p.initial_noise = rng.normal_mat(model.n_latent(), model.latent_dim());
  expect_error([&] { ctx.generate(p); }, "initial noise has 32 values, the latent of 20 frames is [2, 8]");
  expect_error([&] { model.latent_tokens(65); }, "n_frames 65 is outside [1, 64]");
#ifdef _OPENMP
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
#endif
  GenerateParams q = params(SamplerKind::LCM, 4, 17);
  q.embedding = ctx.embed(kText);
  q.control = Golden("e2e_fpt").in("phase");
  ctx.generate_features(q);
  g_mallocs = 0;
  g_counting = true;
  ctx.generate_features(q);
  g_counting = false;
  EXPECT_EQ(g_mallocs.load(), 0);
#ifdef _OPENMP
  omp_set_num_threads(threads);
#endif
}

// A ControlNet whose phase encoder pools into another token count than the VAE's is a load error.
TEST(Pipeline, FramesPerTokenMismatchIsALoadError) {
  const std::string d = model_copy("fpt_mismatch", [](nlohmann::json& j) { fpt_edit(j, /*controlnets=*/false); });
  expect_error([&] { Model::load(d); }, "controlnet_lcm phase_encoder.frames_per_token 0 differs from the VAE's 16");
  std::filesystem::remove_all(d);
}

// ---- text a user writes: the word map (word_map.json) --------------------------------------------------------

namespace {
// A scratch copy of the test model with a word_map.json of `map_json` (nothing written when empty).
std::string model_with_word_map(const std::string& tag, const std::string& map_json) {
  const std::string d = model_copy(tag, [](nlohmann::json&) {});
  if (!map_json.empty()) std::ofstream(d + "/word_map.json") << map_json;
  return d;
}
}  // namespace

TEST(Pipeline, WordMapMapsReportsAndRefuses) {
  const std::string d = model_with_word_map(
      "wordmap", R"({"format": "bpc-word-map", "format_version": 1, "map": {"jogging": "runs", "strolls": "walks"}})");
  const Model model = Model::load(d);
  EXPECT_EQ(model.word_map_size(), 2);
  EXPECT_EQ(test_model().word_map_size(), 0);  // a model without word_map.json loads as before
  const TextReading r = model.read_text("A person jogging, then strolls");
  EXPECT_EQ(r.text(), "a person runs <unk> walks");
  ASSERT_EQ(r.mapped.size(), 2u);
  EXPECT_EQ(r.mapped[0].first, "jogging");
  EXPECT_EQ(r.mapped[0].second, "runs");
  EXPECT_EQ(r.unknown, std::vector<std::string>{"then"});
  EXPECT_EQ(r.known, 4);
  EXPECT_EQ(model.unknown_words("a person jogging then"), std::vector<std::string>{"then"});
  // The mapped text embeds as the text written with the vocabulary words, bit for bit.
  Context ctx(model);
  TextReading er;
  const Mat e1 = ctx.embed("a person jogging", &er);
  EXPECT_EQ(er.mapped.size(), 1u);
  EXPECT_EQ((e1 - ctx.embed("a person runs")).cwiseAbs().maxCoeff(), 0.0f);
  // No known word: refused by embed, validate and generate (the context keeps its motion).
  EXPECT_EQ(model.read_text("qwerty zorble").known, 0);
  expect_error([&] { ctx.embed("qwerty zorble"); }, "text 'qwerty zorble': no word is known to the model");
  ctx.generate(params(SamplerKind::LCM, 1, 8));
  const Mat before = ctx.last().features;
  GenerateParams p = params(SamplerKind::LCM, 1, 8);
  p.text = "qwerty";
  expect_error([&] { model.validate(p); }, "no word is known to the model (unknown: qwerty)");
  expect_error([&] { ctx.generate(p); }, "no word is known to the model (unknown: qwerty)");
  EXPECT_EQ((ctx.last().features - before).cwiseAbs().maxCoeff(), 0.0f);
  p.text = "jogging";  // a mapped word alone is known
  EXPECT_NO_THROW(ctx.generate(p));
  std::filesystem::remove_all(d);
}

TEST(Pipeline, BadWordMapIsALoadError) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {R"({"format": "bpc-word-map", "format_version": 1, "map": {"jog": "flies"}})",
       "word map: 'jog' -> 'flies': the target is not a word of the vocabulary"},
      {R"({"format": "bpc-word-map", "format_version": 1, "map": {"runs": "walks"}})", "'runs' is in the vocabulary"},
      {R"({"format": "bpc-word-map", "format_version": 2, "map": {}})", "format_version 2 is not supported"},
      {R"({"format": "other", "format_version": 1, "map": {}})", "\"format\" is not \"bpc-word-map\""},
      {R"({"format": "bpc-word-map", "format_version": 1, "map": {"jog": 3}})", "entry 'jog' is not a string"},
      {R"({"format": "bpc-word-map", "format_version": 1})", "no \"map\" object"},
      {"{not json", "word_map.json"},
  };
  for (size_t i = 0; i < cases.size(); ++i) {
    const std::string d = model_with_word_map("badmap" + std::to_string(i), cases[i].first);
    expect_error([&] { Model::load(d); }, cases[i].second);
    std::filesystem::remove_all(d);
  }
}

// ---- long motions and text timelines (windowed generation) --------------------------------------------------
// fpt_model(): max_frames 64, 16 frames per token -> windows of 64 frames (4 tokens), default overlap and
// transition 2 tokens (32 frames).

TEST(Pipeline, LongMotionWindowPlan) {
  const Model& model = fpt_model();
  GenerateParams p = params(SamplerKind::LCM, 1, 200);
  ASSERT_TRUE(model.windowed(p));
  const std::vector<WindowPlan> plan = model.plan_windows(p);
  // windows every 64 - 32 frames: [0, 64), [32, 96), [64, 128), [96, 160), [128, 192), [160, 200)
  ASSERT_EQ(plan.size(), 6u);
  for (size_t k = 0; k < plan.size(); ++k) {
    EXPECT_EQ(plan[k].start, 32 * static_cast<int>(k));
    EXPECT_EQ(plan[k].frames, k + 1 < plan.size() ? 64 : 40);
    EXPECT_EQ(plan[k].overlap, k ? 32 : 0);
    EXPECT_EQ(plan[k].inpainted, k ? 32 : 0);
    EXPECT_EQ(plan[k].segment, 0);
  }
  p.overlap_frames = 16;  // 1 token: windows every 48 frames
  EXPECT_EQ(model.plan_windows(p)[1].start, 48);
  p.overlap_frames = 20;  // rounded to 1 token
  EXPECT_EQ(model.plan_windows(p)[1].overlap, 16);
  p.overlap_frames = 48;
  expect_error([&] { model.plan_windows(p); }, "overlap_frames 48 is more than half a window (32 frames");
  p.overlap_frames = -1;
  expect_error([&] { model.validate(p); }, "overlap_frames -1 is outside");
  p.overlap_frames = 0;
  p.n_frames = kMaxLongFrames + 1;
  expect_error([&] { model.validate(p); }, "n_frames 20001 is outside [1, 20000]");
  p.n_frames = 0;
  expect_error([&] { model.validate(p); }, "n_frames 0 is outside [1, 20000]");
  p.n_frames = 100;
  p.initial_noise = Mat::Zero(4, model.latent_dim());
  expect_error([&] { model.validate(p); }, "initial_noise is for single-window generations");
  // Without a time-invariant latent there is no windowed generation.
  GenerateParams q = params(SamplerKind::LCM, 1, 65);
  expect_error([&] { test_model().validate(q); }, "n_frames 65 is outside [1, 64] (the model's max_frames");
  q.n_frames = 64;
  q.timeline = {{0, kText, {}}};
  q.text.clear();
  expect_error([&] { test_model().validate(q); }, "a timeline needs a model with a time-invariant latent");
}

TEST(Pipeline, LongMotionContinuesTheFirstWindow) {
  const Model& model = fpt_model();
  for (SamplerKind k : {SamplerKind::LCM, SamplerKind::DDIM, SamplerKind::Flow}) {
    Context ctx(model);
    GenerateParams p = params(k, k == SamplerKind::LCM ? 2 : 4, 200, 3);
    std::vector<std::pair<int, int>> calls;
    ctx.set_progress([&](int step, int total) {
      calls.emplace_back(step, total);
      return true;
    });
    const Motion m = ctx.generate(p);
    ASSERT_EQ(m.n_frames(), 200);
    EXPECT_EQ(m.positions.rows(), 200);  // kinematics (and the foot lock) over the whole motion
    EXPECT_TRUE(m.features.allFinite() && m.positions.allFinite());
    EXPECT_EQ(m.windows.size(), 6u);
    ASSERT_EQ(m.seam_mismatch.size(), 5u);
    const int steps = model.steps_for(p);
    ASSERT_FALSE(calls.empty());
    EXPECT_EQ(calls.back(), std::make_pair(6 * steps, 6 * steps));  // progress over every window's steps
    // The first window is a plain generation of 64 frames with the same seed: until the first overlap the
    // long motion is that generation, bit for bit.
    GenerateParams one = p;
    one.n_frames = 64;
    const Mat first = ctx.generate_features(one).features_norm;
    EXPECT_EQ((m.features_norm.topRows(32) - first.topRows(32)).cwiseAbs().maxCoeff(), 0.0f) << sampler_kind_name(k);
    // Deterministic; and inpainting makes each window agree with the motion before it over their overlap
    // better than independent windows do.
    ctx.set_progress({});
    EXPECT_EQ((ctx.generate_features(p).features_norm - m.features_norm).cwiseAbs().maxCoeff(), 0.0f);
    p.inpaint = false;
    const Motion free = ctx.generate_features(p);
    double with = 0, without = 0;
    for (size_t i = 0; i < m.seam_mismatch.size(); ++i) with += m.seam_mismatch[i], without += free.seam_mismatch[i];
    EXPECT_LT(with, without) << sampler_kind_name(k);
    EXPECT_GT((free.features_norm - m.features_norm).cwiseAbs().maxCoeff(), 0.0f);
  }
}

TEST(Pipeline, LongMotionWithControlAndCancel) {
  const Model& model = fpt_model();
  Context ctx(model);
  GenerateParams p = params(SamplerKind::LCM, 1, 150);
  ctx.generate_features(p);
  p.control = model.apply_edits(ctx.extract_phase(), std::vector<std::string>{"right_arm.A*=1.5@20:120:5"});
  ASSERT_EQ(p.control.rows(), 150);
  const Motion m = ctx.generate(p);
  EXPECT_EQ(m.n_frames(), 150);
  EXPECT_TRUE(m.features.allFinite());
  p.control = Mat(p.control.topRows(100));  // a copy first: assigning its own block to a matrix reads freed memory
  expect_error([&] { ctx.generate(p); }, "control phase has 100 frames, generating 150");
  p.control.resize(0, 0);
  ctx.set_progress([](int step, int) { return step < 3; });
  EXPECT_THROW(ctx.generate(p), Cancelled);
  EXPECT_EQ((ctx.last().features - m.features).cwiseAbs().maxCoeff(), 0.0f);  // the previous motion stays
}

// The windowed generation against its Python reference (bpc_ref.windowed, golden e2e_windowed): the window plans
// exactly, the features (every frame, every 8th column) within kTolE2E, for a long motion, a timeline, DDIM, a
// continuation and a prefix continued by a timeline.
TEST(Pipeline, WindowedMatchesPython) {
  const Model& model = fpt_model();
  const Golden g("e2e_windowed");
  const std::vector<std::int64_t> cols = g.z.at("in.columns").values<std::int64_t>();
  const char* texts[] = {kText, "A Person WALKS forward, slowly!", "a person moonwalks around"};
  Context ctx(model);
  auto check = [&](const std::string& name, GenerateParams p) {
    SCOPED_TRACE(name);
    const std::vector<std::int64_t> ref_plan = g.z.at("plan." + name).values<std::int64_t>();
    const std::vector<WindowPlan> plan = model.plan_windows(p);
    ASSERT_EQ(plan.size() * 5, ref_plan.size());
    for (size_t w = 0; w < plan.size(); ++w) {
      const WindowPlan& x = plan[w];
      EXPECT_EQ((std::vector<std::int64_t>{x.start, x.frames, x.overlap, x.inpainted, x.segment}),
                std::vector<std::int64_t>(ref_plan.begin() + 5 * w, ref_plan.begin() + 5 * w + 5));
    }
    const Mat f = ctx.generate_features(p).features_norm;
    Mat sub(f.rows(), static_cast<Eigen::Index>(cols.size()));
    for (size_t c = 0; c < cols.size(); ++c) sub.col(static_cast<Eigen::Index>(c)) = f.col(cols[c]);
    expect_close(sub, g, name, kTolE2E);
  };
  GenerateParams p = params(SamplerKind::LCM, 2, 150, 5);
  check("lcm2_150", p);
  p = params(SamplerKind::Flow, 3, 200, 3);
  p.guidance = 2.0;
  p.text.clear();
  p.timeline = {{0, texts[0], {}}, {70, texts[1], {}}, {130, texts[2], {}}};
  check("flow3_timeline_200", p);
  p = params(SamplerKind::DDIM, 10, 100, 9);
  p.text = texts[1];
  check("ddim10_100", p);
  p = params(SamplerKind::LCM, 1, 150, 11);
  p.text = texts[1];
  p.prefix = g.in("prefix");
  check("lcm1_prefix_150", p);
  p.text.clear();
  p.timeline = {{0, texts[1], {}}, {100, texts[2], {}}};
  check("lcm1_prefix_timeline_150", p);
  // the inpaint ramp: of the 2 known tokens, the second keeps half of the sampler's own
  p = params(SamplerKind::Flow, 3, 150, 4);
  p.guidance = 2.0;
  p.inpaint_ramp = 1;
  check("flow3_ramp1_150", p);
  const Mat ramped = ctx.generate_features(p).features_norm;
  p.inpaint_ramp = 0;  // the hard replacement: another motion from the second window on
  EXPECT_GT((ctx.generate_features(p).features_norm - ramped).cwiseAbs().maxCoeff(), 1e-4);
}

// Continuing a given motion: the result starts with the prefix, the first window inpaints its last tokens.
TEST(Pipeline, PrefixContinuesAMotion) {
  const Model& model = fpt_model();
  Context ctx(model);
  const Mat prefix = ctx.generate_features(params(SamplerKind::LCM, 2, 70, 11)).features;  // 70 frames: 4 whole tokens
  GenerateParams p = params(SamplerKind::LCM, 2, 150, 5);
  p.text = "a person runs forward";
  p.prefix = prefix;
  ASSERT_TRUE(model.windowed(p));
  const std::vector<WindowPlan> plan = model.plan_windows(p);
  EXPECT_EQ(plan[0].start, 64 - 32);   // the last overlap (2 tokens) of the prefix's whole tokens
  EXPECT_EQ(plan[0].overlap, 70 - 32);  // every prefix frame the window covers is cross-faded
  EXPECT_EQ(plan[0].inpainted, 32);
  EXPECT_EQ(plan.back().start + plan.back().frames, 150);
  const Motion m = ctx.generate(p);
  ASSERT_EQ(m.n_frames(), 150);
  EXPECT_TRUE(m.positions.allFinite());
  const Mat pn = model.normalise(prefix);
  EXPECT_EQ((m.features_norm.topRows(32) - pn.topRows(32)).cwiseAbs().maxCoeff(), 0.0f);  // the prefix, as given
  ASSERT_EQ(m.seam_mismatch.size(), plan.size());  // the first window is compared with the prefix too
  p.inpaint = false;
  const Motion free = ctx.generate_features(p);
  EXPECT_LT(m.seam_mismatch[0], free.seam_mismatch[0]);  // inpainting: the continuation agrees with the prefix
  p.inpaint = true;
  auto bad = [&](const Mat& pre, int frames, const std::string& msg) {
    GenerateParams b = p;
    b.prefix = pre;
    b.n_frames = frames;
    expect_error([&] { model.validate(b); }, msg);
  };
  bad(prefix.topRows(10), 150, "prefix has 10 frames; at least one latent token (16 frames) is needed");
  bad(prefix, 70, "prefix has 70 frames; n_frames 70 (which counts them) must be larger");
  bad(prefix.leftCols(10), 150, "prefix has 10 feature columns");
  Mat nan = prefix;
  nan(3, 3) = std::numeric_limits<float>::quiet_NaN();
  bad(nan, 150, "prefix contains NaN or infinity");
  // A timeline after the prefix: segment 0 continues it, segment 1 (frames counted from the prefix's first)
  // takes over after it; the prefix's kept frames are the same as with one text.
  GenerateParams t = p;
  t.text.clear();
  t.timeline = {{0, "a person runs forward", {}}, {100, "a person waves with the right hand", {}}};
  const std::vector<WindowPlan> tplan = model.plan_windows(t);
  EXPECT_EQ(tplan[0].start, plan[0].start);
  EXPECT_EQ(tplan[0].overlap, plan[0].overlap);
  EXPECT_EQ(tplan[0].inpainted, plan[0].inpainted);
  EXPECT_EQ(tplan[0].segment, 0);
  const auto seg1 = std::find_if(tplan.begin(), tplan.end(), [](const WindowPlan& w) { return w.segment == 1; });
  ASSERT_NE(seg1, tplan.end());
  EXPECT_EQ(seg1->start, 96 - 16);  // segment 1 from the start of its transition (32 frames centred on 96)
  const Motion tm = ctx.generate_features(t);
  ASSERT_EQ(tm.n_frames(), 150);
  EXPECT_EQ((tm.features_norm.topRows(32) - pn.topRows(32)).cwiseAbs().maxCoeff(), 0.0f);
  EXPECT_GT((tm.features_norm.bottomRows(30) - m.features_norm.bottomRows(30)).cwiseAbs().maxCoeff(), 0.0f);
  t.timeline[1].start_frame = 80;  // rounded to 80: its transition would begin at frame 64, inside the prefix
  expect_error([&] { model.validate(t); }, "timeline segment 1 (frame 80) starts its transition at frame 64");
  GenerateParams q = params(SamplerKind::LCM, 1, 40);
  q.prefix = Mat::Zero(20, model.n_features());
  expect_error([&] { test_model().validate(q); }, "a prefix needs a model with a time-invariant latent");
}

TEST(Pipeline, SplitThen) {
  using V = std::vector<std::string>;
  EXPECT_EQ(split_then("A person walks forward and then waves."), (V{"a person walks forward", "waves"}));
  EXPECT_EQ(split_then("walks, then runs, then bows"), (V{"walks", "runs", "bows"}));
  EXPECT_EQ(split_then("a person waves"), (V{"a person waves"}));
  EXPECT_EQ(split_then("then then walks and then"), (V{"walks"}));
  EXPECT_EQ(split_then("Thenceforth walks"), (V{"thenceforth walks"}));  // only the word "then"
  EXPECT_TRUE(split_then("123 !").empty());
}

TEST(Pipeline, TimelinePlanAndErrors) {
  const Model& model = fpt_model();
  GenerateParams p = params(SamplerKind::LCM, 1, 200);
  p.text.clear();
  p.timeline = {{0, "a person walks forward", {}}, {70, "a person waves with the right hand", {}}, {130, "runs", {}}};
  const std::vector<WindowPlan> plan = model.plan_windows(p);
  // starts rounded to tokens: 0, 64, 128; transitions of 32 frames centred on them
  ASSERT_GE(plan.size(), 3u);
  EXPECT_EQ(plan[0].start, 0);
  EXPECT_EQ(plan[0].segment, 0);
  int seg1 = -1, seg2 = -1;
  for (size_t k = 0; k < plan.size(); ++k) {
    if (plan[k].segment == 1 && seg1 < 0) seg1 = static_cast<int>(k);
    if (plan[k].segment == 2 && seg2 < 0) seg2 = static_cast<int>(k);
  }
  ASSERT_GT(seg1, 0);
  ASSERT_GT(seg2, seg1);
  EXPECT_EQ(plan[seg1].start, 64 - 16);
  EXPECT_EQ(plan[seg1].overlap, 32);
  EXPECT_EQ(plan[seg1].inpainted, 16);  // the previous text's half
  EXPECT_EQ(plan[seg2].start, 128 - 16);
  EXPECT_EQ(plan.back().start + plan.back().frames, 200);
  for (size_t k = 1; k < plan.size(); ++k)  // every window continues the one before it
    EXPECT_LT(plan[k].start, plan[k - 1].start + plan[k - 1].frames);
  Context ctx(model);
  const Motion m = ctx.generate(p);
  EXPECT_EQ(m.n_frames(), 200);
  EXPECT_TRUE(m.positions.allFinite());
  // Before the first transition the motion is the first text's: a one-text generation up to the transition's end.
  GenerateParams one = params(SamplerKind::LCM, 1, 64 + 16);
  one.text = "a person walks forward";
  const Mat first = ctx.generate_features(one).features_norm;
  EXPECT_EQ((m.features_norm.topRows(48) - first.topRows(48)).cwiseAbs().maxCoeff(), 0.0f);
  // Embeddings instead of texts give the same motion.
  GenerateParams e = p;
  for (auto& seg : e.timeline) seg.embedding = ctx.embed(seg.text), seg.text.clear();
  EXPECT_EQ((ctx.generate_features(e).features_norm - m.features_norm).cwiseAbs().maxCoeff(), 0.0f);

  auto bad = [&](std::vector<TimelineSegment> tl, const std::string& msg, int frames = 200) {
    GenerateParams b = p;
    b.timeline = std::move(tl);
    b.n_frames = frames;
    expect_error([&] { model.validate(b); }, msg);
  };
  bad({{10, "walks", {}}}, "timeline segment 0 (frame 10): the first segment must start at frame 0");
  bad({{0, "walks", {}}, {100, "runs", {}}, {80, "waves", {}}}, "timeline segment 2 (frame 80): starts before or with segment 1");
  bad({{0, "walks", {}}, {250, "runs", {}}}, "timeline segment 1 (frame 250): start frame 250 is outside the motion [0, 200)");
  bad({{0, "walks", {}}, {-5, "runs", {}}}, "start frame -5 is outside");
  bad({{0, "walks", {}}, {100, "", {}}}, "timeline segment 1 (frame 100): empty text");
  bad({{0, "walks", {}}, {100, "qwerty", {}}}, "timeline segment 1 (frame 100): text 'qwerty': no word is known");
  bad({{0, "walks", {}}, {20, "runs", {}}}, "timeline segment 0 (frame 0) is 16 frames long");
  bad({{0, "walks", {}}, {180, "runs", {}}}, "timeline segment 1 (frame 180) is 24 frames long (to the end of the motion)");
  bad({{0, "walks", Mat::Zero(1, 3)}}, "timeline segment 0 (frame 0): text embedding has 3 values");
  GenerateParams both = p;
  both.text = kText;
  expect_error([&] { model.validate(both); }, "give either a text (or embedding) or a timeline, not both");
  GenerateParams tr = p;
  tr.transition_frames = 40;  // rounded to 2 tokens (32 frames)
  EXPECT_NO_THROW(model.validate(tr));
  tr.transition_frames = 64;
  expect_error([&] { model.validate(tr); }, "transition_frames 64 is more than half a window");
}

TEST(Pipeline, BvhAndJsonOutput) {
  const Model& model = test_model();
  Context ctx(model);
  const Motion& m = ctx.generate(params(SamplerKind::LCM, 1, 20));
  const std::string dir = std::filesystem::temp_directory_path().string();
  const std::string bvh = dir + "/bpc_test_pipeline_" + std::to_string(::getpid()) + ".bvh";
  const std::string js = dir + "/bpc_test_pipeline_" + std::to_string(::getpid()) + ".json";
  model.write_bvh(bvh, m);
  model.write_json(js, m);
  const skel::Bvh b = skel::read_bvh(bvh);
  EXPECT_EQ(b.n_frames, 20);
  const auto j = nlohmann::json::parse(std::ifstream(js));
  EXPECT_EQ(j["n_frames"], 20);
  EXPECT_EQ(j["positions"].size(), 20u);
  // A written BVH is a valid reference motion: features, phase, control.
  const Mat f = model.load_bvh_features(bvh);
  EXPECT_EQ(f.rows(), 20);  // the same length: control round trips keep their frame count
  const phase::PhaseParams ph = ctx.extract_phase(model.normalise(f));
  EXPECT_EQ(ph.n_frames(), 20);
  GenerateParams p = params(SamplerKind::LCM, 1, 20);
  p.control = model.apply_edits(ph, std::vector<std::string>{"right_arm.A*=1.5"});
  EXPECT_EQ(ctx.generate(p).n_frames(), 20);
  std::remove(bvh.c_str());
  std::remove(js.c_str());
}

TEST(Pipeline, ReferenceBvh) {
  const Model& model = test_model();
  Context ctx(model);
  const Mat f = model.load_bvh_features(data_path("golden/pipeline_synthetic.bvh"));
  EXPECT_EQ(f.cols(), 257);
  EXPECT_GE(f.rows(), 10);
  const phase::PhaseParams ph = ctx.extract_phase(model.normalise(f));
  EXPECT_TRUE(ph.A.allFinite() && ph.S.allFinite());
  expect_error([&] { model.load_bvh_features(data_path("golden/no_such_file.bvh")); }, "no_such_file.bvh");
}

TEST(Pipeline, BadInputs) {
  const Model& model = test_model();
  Context ctx(model);
  GenerateParams p = params(SamplerKind::LCM, 1);
  p.n_frames = 0;
  expect_error([&] { ctx.generate(p); }, "n_frames 0 is outside [1, 64]");
  p.n_frames = 65;
  expect_error([&] { ctx.generate(p); }, "n_frames 65 is outside [1, 64]");
  p = params(SamplerKind::LCM, 3);
  expect_error([&] { ctx.generate(p); }, "no timestep table for 3 steps");
  p = params(SamplerKind::LCM, 1);
  p.embedding = Mat::Zero(1, model.text_dim());
  p.embedding(0, 3) = std::numeric_limits<float>::quiet_NaN();
  expect_error([&] { ctx.generate(p); }, "text embedding contains NaN");
  p.embedding = Mat::Zero(1, 3);
  expect_error([&] { ctx.generate(p); }, "text embedding has 3 values");
  p = params(SamplerKind::LCM, 1);
  p.text = "  !!! ";
  expect_error([&] { ctx.generate(p); }, "has no words");
  p = params(SamplerKind::LCM, 1);
  p.control = Mat::Zero(7, model.manifold_width());
  expect_error([&] { ctx.generate(p); }, "control phase has 7 frames, generating 8");
  p.control = Mat::Zero(8, 5);
  expect_error([&] { ctx.generate(p); }, "control phase has 5 columns");
  p.control = Mat::Zero(8, model.manifold_width());
  p.control(2, 2) = std::numeric_limits<float>::infinity();
  expect_error([&] { ctx.generate(p); }, "control phase contains NaN");
  p = params(SamplerKind::DDIM, 2);
  p.control = Mat::Zero(8, model.manifold_width());
  expect_error([&] { ctx.generate(p); }, "no Phase ControlNet for the ddim sampler");
  p = params(SamplerKind::LCM, 1);
  p.guidance = std::numeric_limits<double>::quiet_NaN();
  expect_error([&] { ctx.generate(p); }, "guidance must be finite");
  p = params(SamplerKind::LCM, 1);
  p.late_guidance = 5.0;
  expect_error([&] { ctx.generate(p); }, "late guidance is a flow sampler setting (sampler lcm)");
  p = params(SamplerKind::Flow, 2);
  p.late_guidance = std::numeric_limits<double>::infinity();
  p.late_guidance_t = 0.5;
  expect_error([&] { ctx.generate(p); }, "late guidance must be finite");
  p.late_guidance = 5.0;
  p.late_guidance_t = 1.5;
  expect_error([&] { ctx.generate(p); }, "must be in [0, 1], got 1.5");
  p.late_guidance_t = std::numeric_limits<double>::quiet_NaN();
  expect_error([&] { ctx.generate(p); }, "must be in [0, 1]");
  p = params(SamplerKind::Flow, 2);
  p.inpaint_ramp = -1;
  expect_error([&] { ctx.generate(p); }, "inpaint_ramp must be in [0, 1000] latent tokens, got -1");
  p.inpaint_ramp = kMaxInpaintRamp + 1;
  expect_error([&] { ctx.generate(p); }, "inpaint_ramp must be in [0, 1000] latent tokens, got 1001");
  // Phase and edits.
  expect_error([&] { ctx.extract_phase(); }, "no motion generated yet");
  Mat bad = Mat::Zero(10, 257);
  bad(3, 200) = std::numeric_limits<float>::quiet_NaN();
  expect_error([&] { ctx.extract_phase(bad); }, "NaN");
  expect_error([&] { ctx.extract_phase(Mat::Zero(10, 12)); }, "features have 12 columns");
  const phase::PhaseParams ph = ctx.extract_phase(Mat::Zero(10, 257));
  expect_error([&] { model.apply_edits(ph, std::vector<std::string>{"tail.A*=2"}); }, "unknown body part 'tail'");
  expect_error([&] { model.apply_edits(ph, std::vector<std::string>{"right_arm.B+=0.1"}); }, "does not carry B");
  expect_error([&] { model.apply_edits(ph, std::vector<std::string>{"right_arm.A+=2"}); }, "A and F are scaled");
  expect_error([&] { model.apply_edits(ph, std::vector<std::string>{"right_arm.A*=2@5:40"}); }, "outside the clip");
  expect_error([&] { model.apply_edits(ph, std::vector<std::string>{"right_arm.A.7*=2"}); }, "phase channels");
  expect_error([&] { model.apply_edits(ph, std::vector<std::string>{"garbage"}); }, "cannot parse edit 'garbage'");
  expect_error([&] { sampler_kind_from_string("euler"); }, "unknown sampler 'euler'");
}

TEST(Pipeline, ModelLoadErrors) {
  expect_error([] { Model::load("/nonexistent/bpc_model"); }, "no model.json");
  {
    const std::string d = model_copy("version", [](nlohmann::json& j) { j["format_version"] = 3; });
    expect_error([&] { Model::load(d); }, "format_version 3 is not supported");
    std::filesystem::remove_all(d);
  }
  {
    const std::string d = model_copy("sha", [](nlohmann::json& j) {
      j["components"]["vae"]["sha256"] = std::string(64, '0');
    });
    expect_error([&] { Model::load(d); }, "checksum mismatch for '" + d + "/vae.npz'");
    std::filesystem::remove_all(d);
  }
  {
    const std::string d = model_copy("nodenoiser", [](nlohmann::json& j) { j["components"].erase("denoiser_ddpm"); });
    const Model m = Model::load(d);
    EXPECT_FALSE(m.has_sampler(SamplerKind::DDIM));
    Context ctx(m);
    expect_error([&] { ctx.generate(params(SamplerKind::DDIM, 2)); }, "the model has no ddim sampler");
    std::filesystem::remove_all(d);
  }
  {
    const std::string d = model_copy("missing", [](nlohmann::json& j) { j["components"]["vae"]["file"] = "gone.npz"; });
    expect_error([&] { Model::load(d); }, "gone.npz': not found");
    std::filesystem::remove_all(d);
  }
}

// ---- issue #12: model directories, failed generations, text ---------------------------------------------
namespace {

std::string sha256_of(const std::string& path) {
  const std::string cmd = "sha256sum '" + path + "'";
  FILE* p = ::popen(cmd.c_str(), "r");
  char buf[65] = {0};
  if (p) {
    if (std::fread(buf, 1, 64, p) != 64) buf[0] = 0;
    ::pclose(p);
  }
  return buf;
}

std::string shape_tuple(const Shape& s) {
  std::string t = "(";
  for (size_t i = 0; i < s.size(); ++i) t += std::to_string(s[i]) + (s.size() == 1 || i + 1 < s.size() ? ", " : "");
  return t + ")";
}

}  // namespace

TEST(Pipeline, ModelJsonNumbersAreRangeChecked) {
  struct Case {
    const char* tag;
    std::function<void(nlohmann::json&)> edit;
    const char* message;
  };
  const std::vector<Case> cases = {
      {"fv", [](nlohmann::json& j) { j["format_version"] = (1LL << 40) + 1; },
       "format_version 1099511627777 is not supported"},
      {"steps", [](nlohmann::json& j) { j["schedule"]["num_train_steps"] = (1LL << 40) + 1; },
       "schedule.num_train_steps: 1099511627777 is outside [2, 100000]"},
      {"lcm", [](nlohmann::json& j) { j["sampling"]["lcm_steps"] = 4294967297LL; },
       "sampling.lcm_steps: 4294967297 is outside [1, 100000]"},
      {"late_t", [](nlohmann::json& j) { j["sampling"]["flow_late_t"] = 1.5; },
       "sampling.flow_late_t must be in [0, 1], got 1.5"},
      {"late_g", [](nlohmann::json& j) { j["sampling"]["flow_late_guidance"] = 1e300; },
       "sampling.flow_late_guidance must be finite"},
      {"ramp", [](nlohmann::json& j) { j["sampling"]["flow_inpaint_ramp"] = -2; },
       "sampling.flow_inpaint_ramp: -2 is outside [0, 1000]"},
      {"vocab", [](nlohmann::json& j) { j.erase("vocabulary"); }, "model.json has no 'vocabulary'"},
      {"vocab_type", [](nlohmann::json& j) { j["vocabulary"] = 3; }, "vocabulary: expected an array of words"},
      {"dotdot", [](nlohmann::json& j) { j["components"]["vae"]["file"] = "../test_model/vae.npz"; },
       "file '../test_model/vae.npz' leaves the model directory"},
      {"abs", [](nlohmann::json& j) { j["components"]["vae"]["file"] = "/etc/passwd"; },
       "file '/etc/passwd' must be a name relative to the model directory"},
      {"skel", [](nlohmann::json& j) { j["skeleton"] = "../../skeleton.json"; }, "leaves the model directory"},
  };
  for (const auto& c : cases) {
    const std::string d = model_copy(c.tag, c.edit);
    try {
      Model::load(d);
      ADD_FAILURE() << c.tag << ": no error";
    } catch (const Error& e) {  // a bpc::Error (BPC_ERR_MODEL), not a JSON library exception
      EXPECT_NE(std::string(e.what()).find(c.message), std::string::npos) << c.tag << ": " << e.what();
    }
    std::filesystem::remove_all(d);
  }
}

TEST(Pipeline, ModelComponentsMustBeRegularFilesInsideTheDirectory) {
  namespace fs = std::filesystem;
  auto expect_load_error = [](const std::string& tag, const std::function<void(const fs::path&)>& change,
                              const std::string& part) {
    const std::string d = model_copy(tag, [](nlohmann::json&) {});
    change(d);
    expect_error([&] { Model::load(d); }, part);
    fs::remove_all(d);
  };
  // a FIFO used to block the load forever, a link to /dev/zero to read until memory ran out
  expect_load_error("fifo", [](const fs::path& d) {
    fs::remove(d / "vae.npz");
    ASSERT_EQ(::mkfifo((d / "vae.npz").c_str(), 0600), 0);
  }, "vae.npz' is a FIFO, not a regular file");
  expect_load_error("devzero", [](const fs::path& d) {
    fs::remove(d / "vae.npz");
    fs::create_symlink("/dev/zero", d / "vae.npz");
  }, "resolves to '/dev/zero', outside the model directory");
  expect_load_error("outside", [](const fs::path& d) {  // the right bytes, but from another tree
    fs::remove(d / "vae.npz");
    fs::create_symlink(fs::canonical(data_path("test_model/vae.npz")), d / "vae.npz");
  }, "outside the model directory");
  expect_load_error("json_fifo", [](const fs::path& d) {
    fs::remove(d / "model.json");
    ASSERT_EQ(::mkfifo((d / "model.json").c_str(), 0600), 0);
  }, "is a FIFO");
  // a link inside the directory is fine
  const std::string d = model_copy("inner_link", [](nlohmann::json&) {});
  fs::rename(fs::path(d) / "vae.npz", fs::path(d) / "vae_real.npz");
  fs::create_symlink("vae_real.npz", fs::path(d) / "vae.npz");
  EXPECT_NO_THROW(Model::load(d));
  fs::remove_all(d);
}

TEST(Pipeline, NonFiniteWeightsAreRefusedAtLoad) {
  namespace fs = std::filesystem;
  std::string d = model_copy("nan", [](nlohmann::json&) {});
  const std::string vae = d + "/vae.npz";
  const NpzFile z = NpzFile::load(vae);
  std::vector<test::ZipEntry> entries;
  std::string poisoned;
  for (const auto& [name, a] : z.arrays()) {
    std::vector<float> v = a.values<float>();
    if (poisoned.empty() && !v.empty()) v[0] = std::numeric_limits<float>::quiet_NaN(), poisoned = name;
    entries.push_back({name + ".npy", test::npy_f32(v, shape_tuple(a.shape)), false});
  }
  const test::Bytes bytes = test::make_zip(entries);
  std::ofstream(vae, std::ios::binary).write(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  nlohmann::json j = nlohmann::json::parse(std::ifstream(d + "/model.json"));
  j["components"]["vae"]["sha256"] = sha256_of(vae);
  std::ofstream(d + "/model.json") << j.dump(1);
  expect_error([&] { Model::load(d); }, "component 'vae': '" + vae + "': tensor '" + poisoned + "' contains NaN");
  fs::remove_all(d);
}

TEST(Pipeline, FailedGenerateLeavesTheContextAsItWas) {
  const Model& model = test_model();
  Context ctx(model);
  const Motion before = ctx.generate(params(SamplerKind::LCM, 1));  // a copy
  ASSERT_GT(before.positions.size(), 0);
  GenerateParams bad = params(SamplerKind::DDIM, 3);
  bad.guidance = 3e38;  // passes validation (finite, float range), makes the motion non-finite
  expect_error([&] { ctx.generate(bad); }, "the generated motion is not finite");
  expect_error([&] { ctx.generate_features(bad); }, "the generated motion is not finite");
  bad.guidance = 1e300;
  expect_error([&] { ctx.generate(bad); }, "guidance must be finite (within float range)");
  bad = params(SamplerKind::LCM, 1);
  bad.text = "a person \xff walks";
  expect_error([&] { ctx.generate(bad); }, "text: invalid UTF-8 at byte offset 9");
  expect_error([&] { ctx.embed(std::string("a person\0walks", 14)); }, "text: contains a NUL byte at offset 8");
  ASSERT_TRUE(ctx.has_last());
  EXPECT_EQ(ctx.last().features, before.features);
  EXPECT_EQ(ctx.last().features_norm, before.features_norm);
  EXPECT_EQ(ctx.last().positions, before.positions);
  EXPECT_EQ(ctx.last().rotations, before.rotations);
  // and the context still generates, the same as a fresh one
  Context fresh(model);
  EXPECT_EQ(ctx.generate(params(SamplerKind::Flow, 2)).features, fresh.generate(params(SamplerKind::Flow, 2)).features);
}
