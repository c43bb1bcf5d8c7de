// Kernel golden tests against tools/bpc_ref/golden.py (float64 references). Tolerances are per element:
// |got - ref| <= tol * (1 + |ref|), stated next to each test.
#include <gtest/gtest.h>

#include "bpc/nn/nn.hpp"
#include "golden.hpp"

using namespace bpc;
using namespace bpc::nn;
using bpc::test::expect_close;
using bpc::test::Golden;

// tol 1e-5: one GEMM of length 12 in float32.
TEST(GoldenKernels, Linear) {
  Golden g("linear");
  WeightMap w = g.weights();
  Linear lin(w, 12, 7);
  w.finish();
  Mat y;
  lin.forward(g.in("x"), y);
  expect_close(y, g, "y", 1e-5);
}

// tol 1e-5.
TEST(GoldenKernels, LinearNoBias) {
  Golden g("linear_nobias");
  WeightMap w = g.weights();
  Linear lin(w, 9, 6, /*bias=*/false);
  w.finish();
  Mat y;
  lin.forward(g.in("x"), y);
  expect_close(y, g, "y", 1e-5);
}

// Linear::forward_concat == forward on the concatenation (exact up to summation order: tol 1e-6 abs).
TEST(Kernels, LinearConcat) {
  WeightMap w = WeightMap::synthetic(3);
  Linear lin(w, 10, 4);
  Mat a = Mat::Random(5, 6), b = Mat::Random(5, 4), ab(5, 10), y1, y2;
  ab << a, b;
  lin.forward(ab, y1);
  lin.forward_concat(a, b, y2);
  EXPECT_LE((y1 - y2).cwiseAbs().maxCoeff(), 1e-6f);
}

// tol 1e-5 (inputs with mean 1.5, std 3).
TEST(GoldenKernels, LayerNorm) {
  Golden g("layer_norm");
  WeightMap w = g.weights();
  LayerNorm ln(w, 24);
  w.finish();
  Mat x = g.in("x");
  ln.forward_(x);
  expect_close(x, g, "y", 1e-5);
}

// Activations: tol 2e-6 (GELU, SiLU, ELU elementwise; Eigen's vectorised erf is the least accurate, ~5e-7);
// softmax tol 2e-6.
TEST(GoldenKernels, Activations) {
  Golden g("activations");
  Mat x = g.in("x");
  Mat y = x;
  gelu_(y);
  expect_close(y, g, "gelu", 2e-6);
  y = x;
  silu_(y);
  expect_close(y, g, "silu", 2e-6);
  y = x;
  elu_(y);
  expect_close(y, g, "elu", 2e-6);
  y = x;
  softmax_rows_(y, g.z.at("in.softmax_scale").values<float>()[0]);
  expect_close(y, g, "softmax", 2e-6);
}

TEST(Kernels, SoftmaxMask) {
  Mat x(2, 4);
  x << 1, 2, 3, 4, 100, -100, 0, 1;
  const Mask m = {0, 1, 0, 1};
  softmax_rows_(x, 1.0f, &m);
  EXPECT_EQ(x(0, 1), 0.0f);
  EXPECT_EQ(x(1, 3), 0.0f);
  EXPECT_NEAR(x(0, 0) + x(0, 2), 1.0f, 1e-6f);
  EXPECT_NEAR(x(1, 0), 1.0f, 1e-6f);
  const Mask all = {1, 1, 1, 1};
  EXPECT_THROW(softmax_rows_(x, 1.0f, &all), Error);
  const Mask short_mask = {0};
  EXPECT_THROW(softmax_rows_(x, 1.0f, &short_mask), Error);
}

// Self-attention, 4 heads, d 16, last 2 keys padded: tol 1e-5.
TEST(GoldenKernels, MultiheadSelfAttention) {
  Golden g("mha_self");
  WeightMap w = g.weights();
  MultiheadAttention mha(w, 16, 4);
  w.finish();
  MultiheadAttention::Scratch s;
  Mat y;
  const Mask m = g.mask("mask");
  mha.self_forward(g.in("x"), &m, y, s);
  expect_close(y, g, "y", 1e-5);
  mha.self_forward(g.in("x"), nullptr, y, s);
  expect_close(y, g, "y_nomask", 1e-5);
}

// Cross-attention, 3 heads, d 12, 6 memory tokens (last 2 padded): tol 1e-5.
TEST(GoldenKernels, MultiheadCrossAttention) {
  Golden g("mha_cross");
  WeightMap w = g.weights();
  MultiheadAttention mha(w, 12, 3);
  w.finish();
  MultiheadAttention::Scratch s;
  Mat y;
  const Mask m = g.mask("mask");
  mha.cross_forward(g.in("x"), g.in("memory"), &m, y, s);
  expect_close(y, g, "y", 1e-5);
  mha.cross_forward(g.in("x"), g.in("memory"), nullptr, y, s);
  expect_close(y, g, "y_nomask", 1e-5);
  const Mask bad = {0, 0};
  EXPECT_THROW(mha.cross_forward(g.in("x"), g.in("memory"), &bad, y, s), Error);
}

namespace {
void run_conv(const char* name) {
  Golden g(name);
  const auto geo = g.z.at("in.geometry").values<std::int64_t>();  // cin, cout, k, stride, pad, dil, bias
  WeightMap w = g.weights();
  Conv1d conv(w, geo[0], geo[1], geo[2], geo[3], geo[4], geo[5], geo[6] != 0);
  w.finish();
  Conv1d::Scratch s;
  Mat y;
  conv.forward(g.in("x"), y, s);
  expect_close(y, g, "y", 1e-5);
}
}  // namespace

// Kernel 41 over a 41-frame window, padding 20 (the phase extractor's shape), 12 -> 4 channels: tol 1e-5.
TEST(GoldenKernels, Conv1dWindow) { run_conv("conv1d_window"); }
// Stride 2, padding 2, dilation 2, no bias: tol 1e-5.
TEST(GoldenKernels, Conv1dStrided) { run_conv("conv1d_strided"); }

// Sinusoids are computed in double: tol 1e-7 (float rounding of values in [-1, 1]).
TEST(GoldenKernels, TimestepSinusoid) {
  Golden g("timestep_sinusoid");
  const Mat t = g.in("t");
  struct V { const char* name; int dim; bool flip; double shift; };
  for (V v : {V{"flip_32", 32, true, 0.0}, V{"noflip_shift1_33", 33, false, 1.0}, V{"flip_768", 768, true, 0.0}}) {
    Mat y(t.cols(), v.dim);
    for (Eigen::Index i = 0; i < t.cols(); ++i) y.row(i) = timestep_sinusoid(t(0, i), v.dim, v.flip, v.shift);
    expect_close(y, g, v.name, 1e-7);
  }
}

// tol 1e-7 (computed in double).
TEST(GoldenKernels, GuidanceScaleEmbedding) {
  Golden g("guidance_embedding");
  const Mat w = g.in("w");
  for (int dim : {256, 17}) {
    Mat y(w.cols(), dim);
    for (Eigen::Index i = 0; i < w.cols(); ++i) y.row(i) = guidance_scale_embedding(w(0, i), dim);
    expect_close(y, g, "dim" + std::to_string(dim), 1e-7);
  }
}

TEST(Kernels, PositionalTable) {
  std::map<std::string, NpyArray> a;
  std::vector<float> v(5 * 1 * 3);
  for (size_t i = 0; i < v.size(); ++i) v[i] = float(i);
  a.emplace("pe", make_f32_array({5, 1, 3}, v));  // MLD's [n, 1, d] form
  WeightMap w(NpzFile::from_arrays(std::move(a), "m.npz"));
  PositionalTable pe(w, "pe", -1, 3);
  w.finish();
  EXPECT_EQ(pe.max_len(), 5);
  Mat x = Mat::Zero(2, 3);
  pe.add_(x, 1);
  EXPECT_EQ(x(0, 0), 3.0f);
  EXPECT_EQ(x(1, 2), 8.0f);
  Mat long_x = Mat::Zero(6, 3);
  try {
    pe.add_(long_x);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("6 rows at offset 0 exceeds the table's 5 positions"), std::string::npos) << e.what();
  }
}

// bpc's GEMM (nn/gemm.hpp) against Eigen's product in double, over edge shapes (rows not a multiple of the tile
// height, columns not a multiple of the panel width, K = 1), every epilogue, the two-operand concat form and
// runtime-packed operands (plain and transposed). tol 1e-5 * (1 + |ref|) (float32 sums of up to 300 terms).
TEST(Gemm, MatchesReferenceOnEdgeShapes) {
  using MatD = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  for (std::int64_t m : {1, 5, 13, 18, 33, 196})
    for (std::int64_t k : {1, 7, 64, 300})
      for (std::int64_t n : {1, 17, 32, 48, 100}) {
        const Mat x = Mat::Random(m, k), w = Mat::Random(k, n), y0 = Mat::Random(m, n);
        const RowVec b = RowVec::Random(n);
        const MatD prod = (x.cast<double>() * w.cast<double>()).rowwise() + b.cast<double>();
        auto check = [&](const Mat& got, const MatD& ref, const char* what) {
          const double err = ((got.cast<double>() - ref).array().abs() / (1.0 + ref.array().abs())).maxCoeff();
          EXPECT_LE(err, 1e-5) << what << " m " << m << " k " << k << " n " << n;
        };
        const PackedWeight pw(w);
        Mat y(m, n);
        gemm_packed(rows_of(x), m, pw.view(), b.data(), y.data(), n);
        check(y, prod, "store");
        gemm_packed(rows_of(x), m, pw.view(), b.data(), y.data(), n, Epilogue::kGelu);
        Mat gelu_ref = prod.cast<float>();
        gelu_(gelu_ref);
        check(y, gelu_ref.cast<double>(), "gelu");
        y = y0;
        gemm_packed(rows_of(x), m, pw.view(), b.data(), y.data(), n, Epilogue::kAdd);
        check(y, prod + y0.cast<double>(), "add");
        if (k > 1) {
          const std::int64_t k0 = k / 3 + 1;
          gemm_packed_concat(rows_of(x.leftCols(k0)), rows_of(x.rightCols(k - k0)), m, pw.view(), b.data(), y.data(), n);
          check(y, prod, "concat");
        }
        std::vector<float> buf;
        const MatD plain = x.cast<double>() * w.cast<double>();
        gemm_packed(rows_of(x), m, pack_panels(w.data(), n, k, n, false, buf), nullptr, y.data(), n);
        check(y, plain, "runtime-packed");
        const Mat wt = w.transpose();
        gemm_packed(rows_of(x), m, pack_panels(wt.data(), k, k, n, true, buf), nullptr, y.data(), n);
        check(y, plain, "runtime-packed transposed");
      }
}

// Threads split output tiles only (columns for few rows, row blocks for many), never K: the result is
// bit-identical to the single-threaded one, and to the same rows computed in another row block.
TEST(Gemm, BitIdenticalAcrossThreadsAndRowBlocks) {
  for (std::int64_t m : {18, 196}) {
    const std::int64_t k = 256, n = 1024;
    const Mat x = Mat::Random(m, k);
    const PackedWeight pw(Mat::Random(k, n));
    const RowVec b = RowVec::Random(n);
    Mat y1(m, n), y2(m, n), rows(m - 5, n);
    serial([&] { gemm_packed(rows_of(x), m, pw.view(), b.data(), y1.data(), n, Epilogue::kGelu); });
#ifdef _OPENMP
    const int prev = omp_get_max_threads();
    omp_set_num_threads(2);
#endif
    gemm_packed(rows_of(x), m, pw.view(), b.data(), y2.data(), n, Epilogue::kGelu);  // 2 threads
#ifdef _OPENMP
    omp_set_num_threads(prev);
#endif
    EXPECT_TRUE((y1.array() == y2.array()).all()) << m << " rows";
    gemm_packed(rows_of(x.bottomRows(m - 5)), m - 5, pw.view(), b.data(), rows.data(), n, Epilogue::kGelu);
    EXPECT_TRUE((y1.bottomRows(m - 5).array() == rows.array()).all()) << m << " rows";
  }
}
