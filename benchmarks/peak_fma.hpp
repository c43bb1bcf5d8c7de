// benchmarks/peak_fma.hpp - the machine's peak float32 FMA rate, shared by bench_aits (every row's % of peak)
// and bench_kernels (BM_PeakFma).
#pragma once

#if defined(__AVX512F__) || (defined(__AVX2__) && defined(__FMA__))
#include <immintrin.h>
#endif

namespace bpc_bench {

// kChains independent accumulator chains kept in registers (a[i] = a[i] * b + c): enough to cover the FMA
// latency on every FMA port (2 ports x 4-5 cycles), so the loop issues one FMA per port per cycle; no memory
// traffic. AVX-512 under __AVX512F__ (16 floats per FMA; 16 chains of the 32 registers), else AVX2 + FMA (8;
// 12 chains: with b and c, 14 of the 16 ymm registers; 16 chains spilled and measured 15 % below what bpc's
// GEMM then reached), else scalar (the compiler's choice). 2 FLOP per lane.
#if defined(__AVX512F__)
inline constexpr int kChains = 16;
inline constexpr int kLanes = 16;
inline const char* const kFmaIsa = "AVX-512";
#elif defined(__AVX2__) && defined(__FMA__)
inline constexpr int kChains = 12;
inline constexpr int kLanes = 8;
inline const char* const kFmaIsa = "AVX2 FMA";
#else
inline constexpr int kChains = 16;
inline constexpr int kLanes = 1;
inline const char* const kFmaIsa = "scalar";
#endif

// `iters` rounds of kChains FMAs; returns a value depending on every chain (so nothing is optimised away).
inline float fma_chains(long iters) {
#if defined(__AVX512F__)
  __m512 a[kChains];
  __m512 b = _mm512_set1_ps(0.999999f), c = _mm512_set1_ps(1e-7f);
  for (int i = 0; i < kChains; ++i) a[i] = _mm512_set1_ps(1.0f + 1e-3f * static_cast<float>(i));
  asm volatile("" : "+v"(b), "+v"(c));  // b, c opaque: the chains cannot be folded at compile time
  for (long it = 0; it < iters; ++it)
#pragma GCC unroll 16
    for (int i = 0; i < kChains; ++i) a[i] = _mm512_fmadd_ps(a[i], b, c);
  for (int i = 1; i < kChains; ++i) a[0] = _mm512_add_ps(a[0], a[i]);
  alignas(64) float v[16];  // stored and summed: GCC 12's _mm512_reduce_add_ps warns (-Wuninitialized)
  _mm512_store_ps(v, a[0]);
  float sum = 0;
  for (float x : v) sum += x;
  return sum;
#elif defined(__AVX2__) && defined(__FMA__)
  __m256 a[kChains];
  __m256 b = _mm256_set1_ps(0.999999f), c = _mm256_set1_ps(1e-7f);
  for (int i = 0; i < kChains; ++i) a[i] = _mm256_set1_ps(1.0f + 1e-3f * static_cast<float>(i));
  asm volatile("" : "+x"(b), "+x"(c));  // b, c opaque: the chains cannot be folded at compile time
  for (long it = 0; it < iters; ++it)
#pragma GCC unroll 16
    for (int i = 0; i < kChains; ++i) a[i] = _mm256_fmadd_ps(a[i], b, c);
  for (int i = 1; i < kChains; ++i) a[0] = _mm256_add_ps(a[0], a[i]);
  alignas(32) float v[8];
  _mm256_store_ps(v, a[0]);
  return v[0] + v[1] + v[2] + v[3] + v[4] + v[5] + v[6] + v[7];
#else
  float a[kChains];
  for (int i = 0; i < kChains; ++i) a[i] = 1.0f + 1e-3f * static_cast<float>(i);
  float b = 0.999999f, c = 1e-7f;
  asm volatile("" : "+x"(b), "+x"(c));
  for (long it = 0; it < iters; ++it)
    for (int i = 0; i < kChains; ++i) a[i] = a[i] * b + c;
  float s = 0;
  for (float x : a) s += x;
  return s;
#endif
}

}  // namespace bpc_bench
