// Per-kernel and skip-transformer benchmarks at the paper's size (d 256, 4 heads, ff 1024, 9 blocks),
// random (synthetic) weights. GFLOP/s counters use analytic FLOP counts (2 per multiply-add of the GEMMs;
// element-wise work is not counted). Threads: OMP_NUM_THREADS (Eigen and bpc's OpenMP loops).
//   ./build/bench_kernels --benchmark_min_time=0.05
#include <benchmark/benchmark.h>

#include <vector>

#include "bpc/nn/nn.hpp"
#include "peak_fma.hpp"

using namespace bpc;
using namespace bpc::nn;

namespace {

constexpr std::int64_t kD = 256, kHeads = 4, kFF = 1024, kLayers = 9;
constexpr std::int64_t kFrames = 196, kMemory = 16, kTokens = 18;

void set_flops(benchmark::State& state, double flops) {
  state.counters["GFLOP/s"] = benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

double mha_flops(double tq, double tk, double d, bool cross) {
  const double proj = cross ? 2 * tq * d * d + 2 * tk * d * 2 * d : 2 * tq * d * 3 * d;
  return proj + 4 * tq * tk * d + 2 * tq * d * d;
}
double layer_flops(double t, double tk, bool decoder) {
  return mha_flops(t, t, kD, false) + (decoder ? mha_flops(t, tk, kD, true) : 0) + 4 * t * kD * kFF;
}
double skip_flops(double t, double tk, bool decoder) {
  return kLayers * layer_flops(t, tk, decoder) + (kLayers - 1) / 2 * 2 * t * 2 * kD * kD;
}

// Eigen sgemm (packs both operands on every product) at the shapes that dominate the pipeline.
void BM_SgemmEigen(benchmark::State& state) {
  const Eigen::Index m = state.range(0), k = state.range(1), n = state.range(2);
  Mat a = Mat::Random(m, k), b = Mat::Random(k, n), c(m, n);
  for (auto _ : state) {
    c.noalias() = a * b;
    benchmark::DoNotOptimize(c.data());
  }
  set_flops(state, 2.0 * m * k * n);
}
// The pipeline's product shapes {rows, K, N}: the VAE decoder's 196 frames (qkv, out_proj, linear1, linear2),
// the denoiser / ControlNet's 18 tokens, the 16-token memory's k|v projection, and the 256 x 1024 x 256 shape.
void pipeline_shapes(benchmark::internal::Benchmark* b) {
  for (auto s : std::vector<std::vector<std::int64_t>>{{196, 256, 768}, {196, 256, 256}, {196, 256, 1024},
                                                       {196, 1024, 256}, {18, 256, 768}, {18, 256, 1024},
                                                       {18, 1024, 256}, {16, 256, 512}, {256, 1024, 256}})
    b->Args(s);
}
BENCHMARK(BM_SgemmEigen)->Apply(pipeline_shapes);

// bpc's GEMM (nn/gemm.hpp) on a weight packed once, at the same shapes; threads as in the pipeline.
void BM_GemmPacked(benchmark::State& state) {
  const std::int64_t m = state.range(0), k = state.range(1), n = state.range(2);
  const Mat a = Mat::Random(m, k);
  const PackedWeight w(Mat::Random(k, n));
  Mat c(m, n);
  for (auto _ : state) {
    gemm_packed(rows_of(a), m, w.view(), nullptr, c.data(), c.outerStride());
    benchmark::DoNotOptimize(c.data());
  }
  set_flops(state, 2.0 * m * k * n);
}
BENCHMARK(BM_GemmPacked)->Apply(pipeline_shapes);

// The attention core of one head (dh 64) of the 196-frame decoder on bpc's GEMM, the small operand packed per
// call as MultiheadAttention does: scores = q k^T [196, 196] (arg 0) and ctx = scores v [196, 64] (arg 1).
void BM_AttentionCoreHead(benchmark::State& state) {
  const bool av = state.range(0) != 0;
  const std::int64_t t = kFrames, dh = kD / kHeads;
  const Mat q = Mat::Random(t, dh), k = Mat::Random(t, dh), p = Mat::Random(t, t);
  std::vector<float> buf;
  Mat c(t, av ? dh : t);
  for (auto _ : state) {
    const PanelsView b = av ? pack_panels(k.data(), dh, t, dh, false, buf) : pack_panels(k.data(), dh, dh, t, true, buf);
    gemm_packed(av ? rows_of(p) : rows_of(q), t, b, nullptr, c.data(), c.outerStride());
    benchmark::DoNotOptimize(c.data());
  }
  set_flops(state, 2.0 * t * t * dh);
  state.SetLabel(av ? "scores v" : "q k^T");
}
BENCHMARK(BM_AttentionCoreHead)->Arg(0)->Arg(1);

// The machine's peak FMA rate on one thread (benchmarks/peak_fma.hpp, the same loop bench_aits measures):
// independent FMA chains on registers, no memory traffic. The GEMM figures above are reported as % of this.
void BM_PeakFma(benchmark::State& state) {
  if (bpc_bench::kLanes == 1) {
    state.SkipWithError("no AVX-512 / AVX2+FMA");
    return;
  }
  constexpr long kSteps = 1L << 16;
  for (auto _ : state) benchmark::DoNotOptimize(bpc_bench::fma_chains(kSteps));
  set_flops(state, 2.0 * bpc_bench::kLanes * bpc_bench::kChains * kSteps);
}
BENCHMARK(BM_PeakFma);

void BM_Linear(benchmark::State& state) {
  const std::int64_t t = state.range(0), in = state.range(1), out = state.range(2);
  Linear lin(WeightMap::synthetic(1), in, out);
  Mat x = Mat::Random(t, in), y;
  for (auto _ : state) {
    lin.forward(x, y);
    benchmark::DoNotOptimize(y.data());
  }
  set_flops(state, 2.0 * t * in * out);
}
BENCHMARK(BM_Linear)->Args({kFrames, kD, kFF})->Args({kFrames, kFF, kD})->Args({kTokens, kD, kFF});

void BM_LayerNorm(benchmark::State& state) {
  LayerNorm ln(WeightMap::synthetic(2), kD);
  Mat x = Mat::Random(kFrames, kD);
  for (auto _ : state) {
    ln.forward_(x);
    benchmark::DoNotOptimize(x.data());
  }
  state.counters["Melem/s"] = benchmark::Counter(kFrames * kD * 1e-6, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_LayerNorm);

template <void (*F)(Mat&)>
void BM_Activation(benchmark::State& state) {
  const Mat x0 = Mat::Random(kFrames, kFF);
  Mat x = x0;
  for (auto _ : state) {
    x = x0;
    F(x);
    benchmark::DoNotOptimize(x.data());
  }
  state.counters["Melem/s"] = benchmark::Counter(kFrames * kFF * 1e-6, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_Activation<gelu_>)->Name("BM_Gelu");
BENCHMARK(BM_Activation<silu_>)->Name("BM_Silu");
BENCHMARK(BM_Activation<elu_>)->Name("BM_Elu");

void BM_Softmax(benchmark::State& state) {
  const Mat x0 = Mat::Random(kFrames, kFrames);
  Mat x = x0;
  for (auto _ : state) {
    x = x0;
    softmax_rows_(x, 0.125f);
    benchmark::DoNotOptimize(x.data());
  }
  state.counters["Melem/s"] = benchmark::Counter(kFrames * kFrames * 1e-6, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_Softmax);

void BM_SelfAttention(benchmark::State& state) {
  const std::int64_t t = state.range(0);
  MultiheadAttention mha(WeightMap::synthetic(3), kD, kHeads);
  MultiheadAttention::Scratch s;
  Mat x = Mat::Random(t, kD), y;
  for (auto _ : state) {
    mha.self_forward(x, nullptr, y, s);
    benchmark::DoNotOptimize(y.data());
  }
  set_flops(state, mha_flops(t, t, kD, false));
}
BENCHMARK(BM_SelfAttention)->Arg(kFrames)->Arg(kTokens);

void BM_CrossAttention(benchmark::State& state) {
  MultiheadAttention mha(WeightMap::synthetic(4), kD, kHeads);
  MultiheadAttention::Scratch s;
  Mat x = Mat::Random(kFrames, kD), mem = Mat::Random(kMemory, kD), y;
  for (auto _ : state) {
    mha.cross_forward(x, mem, nullptr, y, s);
    benchmark::DoNotOptimize(y.data());
  }
  set_flops(state, mha_flops(kFrames, kMemory, kD, true));
}
BENCHMARK(BM_CrossAttention);

// Conv1d: the phase extractor's first conv (66 velocity channels -> 22, kernel 41 over 41 frames,
// padding 20) and a small-kernel phase-encoder conv (20 -> 256, kernel 3, padding 1 over 196 frames).
void BM_Conv1d(benchmark::State& state) {
  const std::int64_t cin = state.range(0), cout = state.range(1), k = state.range(2), t = state.range(3);
  Conv1d conv(WeightMap::synthetic(5), cin, cout, k, 1, k / 2);
  Conv1d::Scratch s;
  Mat x = Mat::Random(t, cin), y;
  for (auto _ : state) {
    conv.forward(x, y, s);
    benchmark::DoNotOptimize(y.data());
  }
  set_flops(state, 2.0 * conv.out_len(t) * cout * cin * k);
}
BENCHMARK(BM_Conv1d)->Args({66, 22, 41, 41})->Args({20, 256, 3, kFrames});

void BM_SkipTransformer(benchmark::State& state) {
  const bool decoder = state.range(0) != 0;
  const std::int64_t t = decoder ? kFrames : kTokens;
  SkipTransformerConfig c;
  c.d_model = kD;
  c.n_heads = kHeads;
  c.ff_size = kFF;
  c.n_layers = kLayers;
  c.decoder = decoder;
  SkipTransformer st(WeightMap::synthetic(6), c);
  SkipTransformer::Scratch s;
  const Mat x0 = Mat::Random(t, kD), mem = Mat::Random(kMemory, kD);
  Mat x;
  for (auto _ : state) {
    x = x0;
    st.forward_(x, decoder ? &mem : nullptr, nullptr, nullptr, nullptr, nullptr, s);
    benchmark::DoNotOptimize(x.data());
  }
  set_flops(state, skip_flops(t, kMemory, decoder));
  state.SetLabel(decoder ? "decoder 196 frames, 16 memory" : "encoder 18 tokens");
}
BENCHMARK(BM_SkipTransformer)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
