// Sampler tests: portable RNG (bit-exact against rng.py), DDPM schedule, DDIM / LCM / flow against
// tools/bpc_ref/schedule.py on a toy predictor (golden case pipeline_sampler, float64 reference).
// Tolerances: RNG exact; alphas_cumprod 1e-14 relative; samplers 2e-5 scaled (|err| / (1 + |ref|)),
// float32 latents through 1-10 steps.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

#include "bpc/core/npz.hpp"
#include "bpc/sampler/all.hpp"
#include "golden.hpp"

using namespace bpc;

namespace {

NpzFile load_golden(const char* name) { return NpzFile::load(test::data_path(std::string("golden/") + name + ".npz")); }

Mat mat_of(const NpyArray& a) {
  const Eigen::Index r = a.shape.size() == 2 ? a.shape[0] : 1, c = a.shape.empty() ? 1 : a.shape.back();
  std::vector<float> v = a.values<float>();
  return ConstMatMap(v.data(), r, c);
}

double scaled_err(const Mat& got, const NpyArray& ref) {
  std::vector<double> r = ref.values<double>();
  EXPECT_EQ(static_cast<size_t>(got.size()), r.size());
  double e = 0;
  for (size_t i = 0; i < r.size() && i < static_cast<size_t>(got.size()); ++i)
    e = std::max(e, std::abs(double(got.data()[i]) - r[i]) / (1 + std::abs(r[i])));
  return e;
}

// eps = tanh(z W^T + b t tscale), as golden_pipeline.toy_predictor.
struct Toy {
  Mat Wc, Wu;
  RowVec bc, bu;
  double tscale;
  int calls_c = 0, calls_u = 0;
  void operator()(const Mat& z, double t, bool cond, Mat& out) {
    const Mat& W = cond ? Wc : Wu;
    const RowVec& b = cond ? bc : bu;
    (cond ? calls_c : calls_u)++;
    const float tt = static_cast<float>(t * tscale);
    out = (z * W.transpose()).rowwise() + b * tt;
    out = out.array().tanh().matrix();
  }
};

Toy make_toy(const NpzFile& g, double tscale) {
  Toy t;
  t.Wc = mat_of(g.at("Wc"));
  t.Wu = mat_of(g.at("Wu"));
  t.bc = mat_of(g.at("bc"));
  t.bu = mat_of(g.at("bu"));
  t.tscale = tscale;
  return t;
}

}  // namespace

// Bit-exact: SplitMix64 words, uniforms and float32 normals equal rng.py's for several seeds.
TEST(Rng, MatchesPythonBitForBit) {
  NpzFile g = load_golden("pipeline_rng");
  std::vector<std::int64_t> seeds = g.at("seeds").values<std::int64_t>();
  for (size_t i = 0; i < seeds.size(); ++i) {
    const std::uint64_t seed = static_cast<std::uint64_t>(seeds[i]);
    const std::string k = std::to_string(i);
    Rng r(seed);
    for (auto w : g.at("u64." + k).values<std::int64_t>()) EXPECT_EQ(r.next_u64(), static_cast<std::uint64_t>(w));
    Rng r2(seed);
    for (double u : g.at("uniform." + k).values<double>()) EXPECT_EQ(r2.uniform(), u);
    Rng r3(seed);
    std::vector<float> n7 = r3.normal(7), n4 = r3.normal(4);
    std::vector<float> e7 = g.at("normal7." + k).values<float>(), e4 = g.at("normal4." + k).values<float>();
    EXPECT_EQ(0, std::memcmp(n7.data(), e7.data(), 7 * sizeof(float))) << "seed " << seed;
    EXPECT_EQ(0, std::memcmp(n4.data(), e4.data(), 4 * sizeof(float))) << "seed " << seed;
  }
  Rng r(2024);
  Mat m = r.normal_mat(64, 64);
  std::vector<float> e = g.at("normal_big").values<float>();
  int mismatches = 0;
  for (int i = 0; i < 4096; ++i) mismatches += m.data()[i] != e[i];
  EXPECT_EQ(mismatches, 0);
}

TEST(Rng, StateRoundTripAndCopies) {
  Rng a(99);
  a.normal(3);
  Rng b = a;
  EXPECT_EQ(a.normal(5), b.normal(5));
  Rng c(0);
  c.set_state(a.state());
  EXPECT_EQ(a.next_u64(), c.next_u64());
}

// alphas_cumprod within 1e-14 relative of torch (float64); timestep tables exact.
TEST(Schedule, MatchesPython) {
  NpzFile g = load_golden("pipeline_schedule");
  DDPMSchedule s;
  std::vector<double> ref = g.at("alphas_cumprod").values<double>();
  ASSERT_EQ(ref.size(), 1000u);
  double e = 0;
  for (int t = 0; t < 1000; ++t) e = std::max(e, std::abs(s.abar(t) - ref[t]) / ref[t]);
  std::printf("[ golden ] alphas_cumprod max rel err %.3g\n", e);
  EXPECT_LE(e, 1e-14);
  for (int n : {50, 10, 7}) {
    std::vector<std::int64_t> r = g.at("ddim" + std::to_string(n)).values<std::int64_t>();
    std::vector<int> ts = ddim_timesteps(n);
    ASSERT_EQ(ts.size(), r.size());
    for (size_t i = 0; i < ts.size(); ++i) EXPECT_EQ(ts[i], r[i]);
  }
  std::vector<std::int64_t> bt = g.at("lcm_boundary_t").values<std::int64_t>();
  std::vector<double> bv = g.at("lcm_boundary").values<double>();
  for (size_t i = 0; i < bt.size(); ++i) {
    LcmBoundary b = lcm_boundary(static_cast<double>(bt[i]));
    EXPECT_DOUBLE_EQ(b.c_skip, bv[2 * i]);
    EXPECT_DOUBLE_EQ(b.c_out, bv[2 * i + 1]);
  }
  EXPECT_EQ(lcm_timesteps(1), (std::vector<int>{799}));
  EXPECT_EQ(lcm_timesteps(2), (std::vector<int>{699, 299}));
  EXPECT_EQ(lcm_timesteps(4), (std::vector<int>{699, 399, 299, 299}));
}

TEST(Schedule, BadInputs) {
  EXPECT_THROW(DDPMSchedule(1), Error);
  EXPECT_THROW(DDPMSchedule(1000, 0.0, 0.012), Error);
  DDPMSchedule s;
  EXPECT_THROW(s.abar(1000), Error);
  EXPECT_THROW(s.abar(-1), Error);
  EXPECT_THROW(ddim_timesteps(0), Error);
  EXPECT_THROW(ddim_timesteps(1000, 1000, 1), Error);  // last timestep would be 1000
  try {
    lcm_timesteps(3);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("available: 1, 2, 4"), std::string::npos) << e.what();
  }
  Mat a = Mat::Zero(2, 3), b = Mat::Zero(3, 2);
  EXPECT_THROW(s.add_noise(a, b, 10), Error);
}

// DDIM: 10 steps with CFG 7.5 and 5 steps without guidance (no unconditional call).
TEST(Samplers, DdimMatchesPython) {
  NpzFile g = load_golden("pipeline_sampler");
  DDPMSchedule s;
  for (auto [steps, guid] : {std::pair<int, double>{10, 7.5}, {5, 1.0}}) {
    Toy toy = make_toy(g, 1e-3);
    Rng rng(11);
    Mat z = rng.normal_mat(4, 6);
    ASSERT_EQ(scaled_err(z, g.at("ddim." + std::to_string(steps) + ".z")), 0.0);
    SamplerScratch scratch;
    ddim_sample(toy, z, s, steps, guid, 1, &scratch);
    const double e = scaled_err(z, g.at("ddim." + std::to_string(steps) + ".out"));
    std::printf("[ golden ] ddim %d steps, cfg %.1f: err %.3g\n", steps, guid, e);
    EXPECT_LE(e, 2e-5);
    EXPECT_EQ(toy.calls_c, steps);
    EXPECT_EQ(toy.calls_u, guid == 1.0 ? 0 : steps);
  }
}

// LCM 1, 2, 4 steps, re-noising drawn from the Rng after z_T (as pipeline.py) and, equivalently, passed in.
TEST(Samplers, LcmMatchesPython) {
  NpzFile g = load_golden("pipeline_sampler");
  DDPMSchedule s;
  for (int steps : {1, 2, 4}) {
    const std::string k = "lcm." + std::to_string(steps);
    Toy toy = make_toy(g, 1e-3);
    Rng rng(21);
    Mat z = rng.normal_mat(4, 6);
    Rng rng_copy = rng;
    Mat z2 = z;
    ASSERT_EQ(scaled_err(z, g.at(k + ".z")), 0.0);
    lcm_sample(toy, z, s, lcm_timesteps(steps), rng);
    const double e = scaled_err(z, g.at(k + ".out"));
    std::printf("[ golden ] lcm %d steps: err %.3g\n", steps, e);
    EXPECT_LE(e, 2e-5);
    EXPECT_EQ(toy.calls_u, 0);
    std::vector<Mat> noises;
    for (int i = 1; i < steps; ++i) noises.push_back(rng_copy.normal_mat(4, 6));
    lcm_sample(toy, z2, s, lcm_timesteps(steps), noises);
    EXPECT_EQ(z, z2);
    // through the dispatcher
    Rng rng3(21);
    Mat z3 = rng3.normal_mat(4, 6);
    SamplerConfig cfg;
    cfg.kind = SamplerKind::LCM;
    cfg.num_steps = steps;
    sample(cfg, toy, z3, s, &rng3);
    EXPECT_EQ(z, z3);
  }
}

TEST(Samplers, FlowMatchesPython) {
  NpzFile g = load_golden("pipeline_sampler");
  for (auto [steps, guid] : {std::pair<int, double>{8, 5.0}, {3, 1.0}}) {
    Toy toy = make_toy(g, 1.0);
    Rng rng(31);
    Mat z = rng.normal_mat(4, 6);
    SamplerConfig cfg;
    cfg.kind = SamplerKind::Flow;
    cfg.num_steps = steps;
    cfg.guidance = guid;
    sample(cfg, toy, z, DDPMSchedule(), nullptr);
    const double e = scaled_err(z, g.at("flow." + std::to_string(steps) + ".out"));
    std::printf("[ golden ] flow %d steps, cfg %.1f: err %.3g\n", steps, guid, e);
    EXPECT_LE(e, 2e-5);
  }
}

TEST(Samplers, Errors) {
  DDPMSchedule s;
  Mat z = Mat::Zero(4, 6);
  auto bad_shape = [](const Mat& zz, double, bool, Mat& out) { out = Mat::Zero(zz.rows(), zz.cols() + 1); };
  EXPECT_THROW(ddim_sample(bad_shape, z, s, 5), Error);
  EXPECT_THROW(flow_sample(bad_shape, z, 5), Error);
  auto ok = [](const Mat& zz, double, bool, Mat& out) { out = zz; };
  EXPECT_THROW(lcm_sample(ok, z, s, {699, 299}, std::vector<Mat>{}), Error);           // missing noise
  EXPECT_THROW(lcm_sample(ok, z, s, {699, 299}, std::vector<Mat>{Mat::Zero(2, 2)}), Error);  // wrong shape
  EXPECT_THROW(lcm_sample(ok, z, s, {1000}, std::vector<Mat>{}), Error);
  EXPECT_THROW(flow_sample(ok, z, 0), Error);
  SamplerConfig cfg;
  cfg.kind = SamplerKind::LCM;
  cfg.num_steps = 2;
  EXPECT_THROW(sample(cfg, ok, z, s, nullptr), Error);  // LCM 2 steps needs an Rng
  EXPECT_EQ(sampler_kind_from_string("ddim"), SamplerKind::DDIM);
  EXPECT_STREQ(sampler_kind_name(SamplerKind::Flow), "flow");
  EXPECT_THROW(sampler_kind_from_string("euler"), Error);
}
