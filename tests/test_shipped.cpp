// The shipped model (data/model) in C++ against pipeline.py in float64 on the same trained weights
// (data/golden/shipped.npz, written by tools/bpc_ref/golden_shipped.py).
//
// Tolerances, per element |got - ref| <= tol * (1 + |ref|): 1e-5 for text embeddings; 1e-4 for the
// samplers end to end (float32 through the text encoder, every denoiser call with CFG and the VAE decoder);
// 1e-4 for the edit round trip, which also runs the phase extractor on the C++-generated motion and feeds
// the extracted phase back through the ControlNet (S compared modulo 1).
#include <gtest/gtest.h>

#include <sstream>
#include <string>
#include <vector>

#include "bpc/pipeline.hpp"
#include "golden.hpp"

using namespace bpc;
using bpc::test::data_path;
using bpc::test::expect_close;
using bpc::test::expect_close_cyclic;
using bpc::test::Golden;

namespace {

const Model& shipped() {
  static const Model m = Model::load(data_path("model"));
  return m;
}

std::string text_of(const Golden& g, const std::string& name) {
  std::string s;
  for (auto v : g.z.at("in." + name).values<std::int64_t>()) s += static_cast<char>(v);
  return s;
}

std::vector<std::string> lines(const std::string& s) {
  std::vector<std::string> out;
  std::istringstream in(s);
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}

GenerateParams params(SamplerKind k, int steps, int frames, std::uint64_t seed) {
  GenerateParams p;
  p.text = "a person waves with the right hand";
  p.n_frames = frames;
  p.seed = seed;
  p.sampler = k;
  p.steps = steps;
  return p;
}

}  // namespace

TEST(ShippedModel, GoldenFileMatchesTheShippedWeights) {
  const Golden g("shipped");
  for (const std::string& line : lines(text_of(g, "checksums"))) {
    const auto space = line.find(' ');
    const std::string name = line.substr(0, space), sum = line.substr(space + 1);
    bool found = false;
    for (const auto& c : shipped().components())
      if (c.name == name) {
        found = true;
        EXPECT_EQ(c.sha256, sum) << name << ": data/golden/shipped.npz is stale; rerun bpc_ref.golden_shipped";
      }
    EXPECT_TRUE(found) << "component " << name << " missing from data/model";
  }
}

TEST(ShippedModel, EmbeddingsMatchPython) {
  Context ctx(shipped());
  const Golden g("shipped");
  const char* texts[] = {"a person waves with the right hand", "a person walks forward"};
  for (int i = 0; i < 2; ++i) expect_close(ctx.embed(texts[i]), g, "emb." + std::to_string(i), 1e-5);
}

TEST(ShippedModel, SamplersMatchPython) {
  Context ctx(shipped());
  const Golden g("shipped");
  expect_close(ctx.generate_features(params(SamplerKind::LCM, 1, 12, 7)).features_norm, g, "lcm1", 1e-4);
  expect_close(ctx.generate_features(params(SamplerKind::DDIM, 10, 12, 7)).features_norm, g, "ddim10", 1e-4);
  expect_close(ctx.generate_features(params(SamplerKind::Flow, 0, 12, 7)).features_norm, g, "flow", 1e-4);
}

TEST(ShippedModel, EditRoundTripMatchesPython) {
  const Model& model = shipped();
  Context ctx(model);
  const Golden g("shipped");
  GenerateParams p = params(SamplerKind::LCM, 1, 24, 11);
  expect_close(ctx.generate(p).features_norm, g, "x", 1e-4);
  const phase::PhaseParams ph = ctx.extract_phase();
  expect_close(ph.A, g, "A", 1e-4);
  expect_close(ph.F, g, "F", 1e-4);
  expect_close_cyclic(ph.S, g, "S", 1e-4);
  p.control = model.apply_edits(ph, lines(text_of(g, "edits")));
  expect_close(p.control, g, "manifold", 1e-4);
  expect_close(ctx.generate(p).features_norm, g, "x2", 1e-4);
}
