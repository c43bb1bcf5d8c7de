// Transformer layers and skip transformers against golden files. Deeper stacks accumulate float32 rounding
// through post-norm layers; measured ~5e-7 for one layer and ~9e-7 for 5-block stacks, so tol 1e-5 for both,
// per element |got - ref| <= tol * (1 + |ref|).
#include <gtest/gtest.h>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "bpc/nn/nn.hpp"
#include "golden.hpp"

using namespace bpc;
using namespace bpc::nn;
using bpc::test::expect_close;
using bpc::test::Golden;

namespace {
constexpr int D = 16, H = 4, FF = 32;  // as tools/bpc_ref/golden.py
}

TEST(GoldenTransformer, EncoderLayer) {
  Golden g("encoder_layer");
  WeightMap w = g.weights();
  EncoderLayer layer(w, D, H, FF);
  w.finish();
  TransformerLayer::Scratch s;
  Mat x = g.in("x");
  const Mask m = g.mask("mask");
  layer.forward_(x, nullptr, &m, nullptr, s);
  expect_close(x, g, "y", 1e-5);
}

TEST(GoldenTransformer, DecoderLayer) {
  Golden g("decoder_layer");
  WeightMap w = g.weights();
  DecoderLayer layer(w, D, H, FF);
  w.finish();
  TransformerLayer::Scratch s;
  Mat x = g.in("x");
  const Mat mem = g.in("memory");
  const Mask mm = g.mask("memory_mask");
  layer.forward_(x, &mem, nullptr, &mm, s);
  expect_close(x, g, "y", 1e-5);
  EXPECT_THROW(layer.forward_(x, nullptr, nullptr, nullptr, s), Error);
}

namespace {

void run_skip(const char* name, bool decoder, bool final_norm) {
  Golden g(name);
  SkipTransformerConfig c;
  c.d_model = D;
  c.n_heads = H;
  c.ff_size = FF;
  c.n_layers = 5;
  c.decoder = decoder;
  c.final_norm = final_norm;
  WeightMap w = g.weights();
  SkipTransformer st(w, c);
  w.finish();
  SkipTransformer::Scratch s;
  const Mat x0 = g.in("x");
  const Mask m = g.mask("mask");
  Mat mem;
  Mask mm;
  if (decoder) {
    mem = g.in("memory");
    mm = g.mask("memory_mask");
  }
  std::vector<Mat> res(c.n_layers);
  for (int l = 0; l < c.n_layers; ++l)
    if (g.has_in("residual." + std::to_string(l))) res[l] = g.in("residual." + std::to_string(l));
  std::vector<Mat> blocks;
  // Twice with the same scratch: the second call reuses the buffers and must give the same result.
  for (int rep = 0; rep < 2; ++rep) {
    Mat x = x0;
    st.forward_(x, decoder ? &mem : nullptr, &m, decoder ? &mm : nullptr, &res, &blocks, s);
    expect_close(x, g, "y", 1e-5);
    ASSERT_EQ(blocks.size(), 5u);
    for (int l = 0; l < c.n_layers; ++l) expect_close(blocks[l], g, "block." + std::to_string(l), 1e-5);
  }
  Mat x = x0;
  st.forward_(x, decoder ? &mem : nullptr, &m, decoder ? &mm : nullptr, nullptr, nullptr, s);
  expect_close(x, g, "y_plain", 1e-5);
  std::vector<Mat> short_res(2);
  EXPECT_THROW(st.forward_(x, decoder ? &mem : nullptr, &m, nullptr, &short_res, nullptr, s), Error);
}

}  // namespace

// Encoder variant (ControlNet / VAE encoder): padding mask, residuals with block 1 absent, no final norm.
TEST(GoldenTransformer, SkipEncoder) { run_skip("skip_encoder", false, false); }
// Decoder variant (VAE decoder): frame mask, memory with mask, residuals on every block, final norm.
TEST(GoldenTransformer, SkipDecoder) { run_skip("skip_decoder", true, true); }

TEST(Transformer, SkipNeedsOddLayers) {
  SkipTransformerConfig c;
  c.n_layers = 4;
  EXPECT_THROW(SkipTransformer(WeightMap::synthetic(1), c), Error);
}

// Result must not depend on the thread count: 50 rows run on one thread with the other helping with the
// products' column panels (with_product_team), each output element computed by the same FMA chain as on one
// thread, so 1 and 2 threads agree bit for bit.
TEST(Transformer, ThreadCountIndependent) {
  SkipTransformerConfig c;
  c.d_model = 64;
  c.n_heads = 4;
  c.ff_size = 128;
  c.n_layers = 3;
  c.decoder = true;
  SkipTransformer st(WeightMap::synthetic(11), c);
  SkipTransformer::Scratch s;
  const Mat x0 = Mat::Random(50, 64), mem = Mat::Random(8, 64);
  Mat a = x0, b = x0;
  serial([&] { st.forward_(a, &mem, nullptr, nullptr, nullptr, nullptr, s); });
  const int prev = omp_get_max_threads();
  omp_set_num_threads(2);
  st.forward_(b, &mem, nullptr, nullptr, nullptr, nullptr, s);
  omp_set_num_threads(prev);
  EXPECT_EQ((a - b).cwiseAbs().maxCoeff(), 0.0f);
}

// The row-parallel path (SkipTransformer splits the rows of a long sequence between OpenMP threads once each
// thread gets at least kMinRowsPerThread rows): 1 and 2 OpenMP threads on 196 frames with a key-padding mask
// and residuals must agree bit for bit (each row's arithmetic is the same whatever rows a thread owns).
TEST(Transformer, RowParallelMatchesSerial) {
#ifdef _OPENMP
  SkipTransformerConfig c;
  c.d_model = 32;
  c.n_heads = 4;
  c.ff_size = 64;
  c.n_layers = 5;
  c.decoder = true;
  SkipTransformer st(WeightMap::synthetic(5), c);
  SkipTransformer::Scratch s1, s2;
  const Mat x0 = Mat::Random(196, 32), mem = Mat::Random(8, 32);
  Mask kpm(196, 0);
  for (int i = 180; i < 196; ++i) kpm[i] = 1;
  std::vector<Mat> res;
  for (int l = 0; l < 5; ++l) res.push_back(Mat::Random(196, 32) * 0.1f);
  Mat a = x0, b = x0;
  std::vector<Mat> blocks_a, blocks_b;
  const int prev = omp_get_max_threads();
  omp_set_num_threads(1);
  st.forward_(a, &mem, &kpm, nullptr, &res, &blocks_a, s1);
  omp_set_num_threads(2);
  st.forward_(b, &mem, &kpm, nullptr, &res, &blocks_b, s2);
  omp_set_num_threads(prev);
  EXPECT_EQ((a - b).cwiseAbs().maxCoeff(), 0.0f);
  ASSERT_EQ(blocks_a.size(), blocks_b.size());
  for (size_t l = 0; l < blocks_a.size(); ++l) EXPECT_EQ((blocks_a[l] - blocks_b[l]).cwiseAbs().maxCoeff(), 0.0f) << l;
#else
  GTEST_SKIP() << "built without OpenMP";
#endif
}
