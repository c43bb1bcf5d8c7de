// The generation pipeline (include/bpc/pipeline.hpp) end to end on data/test_model against
// data/golden/e2e_*.npz (tools/bpc_ref/golden_e2e.py: pipeline.py in float64 on the same tiny random model).
//
// Tolerances are per element |got - ref| <= tol * (1 + |ref|). The C++ runs in float32, the reference in
// float64: a single component agrees to ~1e-6, a whole pipeline (text encoder -> several denoiser calls with
// CFG -> VAE decoder) accumulates rounding through every step, so the end-to-end tolerance is 1e-4 (measured
// values are printed: typically a few 1e-6 to 1e-5). The edit round trip also goes through the phase
// extractor on the C++-generated motion, so it gets 1e-3.
#include <gtest/gtest.h>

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
#include "npz_builder.hpp"

using namespace bpc;
using bpc::test::data_path;
using bpc::test::expect_close;
using bpc::test::expect_close_cyclic;
using bpc::test::Golden;

// ---- allocation counting (glibc): every heap allocation, Eigen's included, goes through malloc ----------
// Not under ASan / TSan, which replace malloc themselves (the asan preset skips the allocation test).
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define BPC_COUNT_MALLOC 0
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define BPC_COUNT_MALLOC 0
#endif
#endif
#ifndef BPC_COUNT_MALLOC
#define BPC_COUNT_MALLOC 1
#endif
namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_mallocs{0};
}  // namespace
#if BPC_COUNT_MALLOC
extern "C" void* __libc_malloc(size_t);
extern "C" void* malloc(size_t n) {
  if (g_counting.load(std::memory_order_relaxed)) g_mallocs.fetch_add(1, std::memory_order_relaxed);
  return __libc_malloc(n);
}
#endif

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
  if (!BPC_COUNT_MALLOC) GTEST_SKIP() << "malloc is the sanitizer's: allocations are not counted";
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
