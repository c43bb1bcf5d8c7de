// bpc/nn/gemm.hpp - bpc's one matrix-product kernel: y = epilogue(x B + bias) with B packed into column
// panels once (weights at load time, the attention operands per call into a reused buffer).
//
// Why not Eigen's product: Eigen packs the right-hand side (the weight) on every product, which was 47 % of
// the denoiser's time and 55 % of the ControlNet's; with a weight packed once at load time the hot loop only
// reads it. The activations (the left operand, T <= ~200 rows) are read in place, row-major: the micro-kernel
// broadcasts one activation at a time against a panel row, so they need no packing.
//
// Layout (PackedWeight, pack_panels): B [K, N] is cut into ceil(N / kPanel) column panels of kPanel floats;
// panel p holds B[k, p kPanel + j] at p K kPanel + k kPanel + j (contiguous along K; columns past N are zero).
//
// Micro-kernel: rows are processed in blocks of at most kMaxRows (a block of r rows and one panel keep 2 r
// accumulator registers); each output element is one chain of FMAs over k = 0..K-1 in order, then + bias,
// then the epilogue. The chain is the same whatever the block, the thread or the thread count, so results do
// not depend on how the work is split (threads only ever split independent output tiles, never K).
//
// Paths (compile time, bpc builds with -march=native): AVX-512F (panels of 32 = 2 zmm, up to 12 rows: 24
// accumulators), AVX2 + FMA (panels of 16 = 2 ymm, up to 6 rows), and a portable plain-C++ kernel in the same
// layout (panels of 16, 4 rows) that the compiler vectorises for whatever it targets.
//
// Threads (gemm_detail::run): inside with_product_team (a short stack driven by one thread) the team claims the
// product's panels; outside any parallel region a large product opens a region of its own and splits panels
// (few rows) or row blocks (many rows); small products, and everything inside other parallel regions or
// serial(), run on the calling thread (docs/kernels.md, Threading).
#pragma once

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <thread>
#include <vector>

#include <Eigen/Core>

#include "bpc/core/tensor.hpp"
#include "bpc/nn/activations.hpp"
#include "bpc/nn/parallel.hpp"

#if defined(__AVX512F__) || (defined(__AVX2__) && defined(__FMA__))
#include <immintrin.h>
#elif defined(__SSE2__)
#include <emmintrin.h>  // _mm_pause
#endif

namespace bpc::nn {

#if defined(__AVX512F__)
inline constexpr int kPanel = 32;    ///< columns per panel (2 zmm)
inline constexpr int kMaxRows = 12;  ///< rows per micro-tile: 24 zmm accumulators of the 32
#elif defined(__AVX2__) && defined(__FMA__)
inline constexpr int kPanel = 16;    // 2 ymm
inline constexpr int kMaxRows = 6;   // 12 ymm accumulators of the 16
#else
inline constexpr int kPanel = 16;
inline constexpr int kMaxRows = 4;
#endif

/// What happens to v = (x B)[i, j] + bias[j] before it is written to y[i, j].
enum class Epilogue {
  kStore,  ///< y = v
  kGelu,   ///< y = gelu(v) (exact erf, the same formula as gelu_)
  kAdd,    ///< y += v (residual connections: y holds the residual; the same rounding as y += (x B + b))
};

/// A view of a packed right-hand side B [k, n] (panel layout above).
struct PanelsView {
  const float* data = nullptr;
  std::int64_t k = 0, n = 0;
};

/// Packs B [k, n] (element (r, c) at b[r * ld + c], or at b[c * ld + r] when `transposed`, i.e. B is the
/// transpose of a row-major [n, k] matrix) into `out` (resized; grows only, so a reused buffer stops
/// allocating once it has seen the largest shape). Returns the view of the packed panels.
inline PanelsView pack_panels(const float* b, std::int64_t ld, std::int64_t k, std::int64_t n, bool transposed,
                              std::vector<float>& out) {
  const std::int64_t panels = (n + kPanel - 1) / kPanel;
  const auto size = static_cast<size_t>(panels * k * kPanel);
  if (out.size() < size) out.resize(size);
  float* dst = out.data();
  for (std::int64_t p = 0; p < panels; ++p) {
    const std::int64_t c0 = p * kPanel, nc = std::min<std::int64_t>(kPanel, n - c0);
    for (std::int64_t r = 0; r < k; ++r, dst += kPanel) {
      for (std::int64_t j = 0; j < nc; ++j) dst[j] = transposed ? b[(c0 + j) * ld + r] : b[r * ld + c0 + j];
      for (std::int64_t j = nc; j < kPanel; ++j) dst[j] = 0.0f;
    }
  }
  return {out.data(), k, n};
}

/// A weight in kernel layout [in, out] (W^T), packed once at load time.
class PackedWeight {
 public:
  PackedWeight() = default;
  explicit PackedWeight(const Mat& w_t) : k_(w_t.rows()), n_(w_t.cols()) {
    pack_panels(w_t.data(), w_t.cols(), k_, n_, false, data_);
  }
  PanelsView view() const { return {data_.data(), k_, n_}; }
  /// Columns [c0, c0 + n) as a packed operand of their own; c0 must start a panel (a multiple of kPanel).
  PanelsView cols(std::int64_t c0, std::int64_t n) const {
    BPC_CHECK(c0 % kPanel == 0 && c0 >= 0 && c0 + n <= n_, "PackedWeight::cols: [", c0, ", ", c0 + n,
              ") is not a panel-aligned column range of ", n_, " columns");
    return {data_.data() + c0 * k_, k_, n};
  }
  std::int64_t rows() const { return k_; }  ///< K (in_features)
  std::int64_t cols() const { return n_; }  ///< N (out_features)

 private:
  std::int64_t k_ = 0, n_ = 0;
  std::vector<float> data_;
};

/// A row-major left operand: element (r, c) at a[r * ld + c].
struct RowsView {
  const float* a = nullptr;
  std::int64_t ld = 0;
  std::int64_t k = 0;  ///< columns (the K range this operand covers)
};

namespace gemm_detail {

// Up to two left operands covering consecutive K ranges (forward_concat: cat(a, b) B without the cat).
struct Lhs {
  RowsView part[2];
  int parts = 1;
};

// Applies the epilogue to row segment v[0..n) of one output row (v already holds x B + bias).
inline void finish_row(float* y, const float* v, int n, Epilogue ep) {
  if (ep == Epilogue::kAdd) {
    for (int j = 0; j < n; ++j) y[j] += v[j];
  } else {
    std::copy(v, v + n, y);
    if (ep == Epilogue::kGelu) gelu_span_(y, n);
  }
}

#if defined(__AVX512F__) || (defined(__AVX2__) && defined(__FMA__))
// gelu_span_'s formula on one packet (__m512 / Packet16f or __m256 / Packet8f) in registers: the same Eigen
// operations in the same order (Eigen's erf is generic_fast_erf_float on packets and scalars alike), without
// storing the tile's row and reading it back through an Eigen map (that round trip made the fused GELU cost
// ~2.5x a whole-array gelu_; the decoder stack is 2-18 % faster without it, measured in alternating runs).
// (GCC 12 warns "__Y is used uninitialized" inside _mm512_min_ps / _mm512_max_ps: its own _mm512_undefined_ps.)
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wuninitialized"
#endif
template <class Packet>
inline Packet gelu_ps(Packet v) {
  using namespace Eigen::internal;
  const Packet e = generic_fast_erf_float(pmul(v, pset1<Packet>(static_cast<float>(M_SQRT1_2))));
  return pmul(pmul(pset1<Packet>(0.5f), v), padd(pset1<Packet>(1.0f), e));
}
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif
#endif

#if defined(__AVX512F__)
// rows x 32 tile: y[i, c0 .. c0 + nc) for rows r0 .. r0 + ROWS of the left operand, panel `b`.
template <int ROWS>
void tile(const Lhs& x, std::int64_t r0, const float* b, const float* bias, std::int64_t c0, int nc, float* y,
          std::int64_t ldy, Epilogue ep) {
  __m512 acc0[ROWS], acc1[ROWS];
  for (int i = 0; i < ROWS; ++i) acc0[i] = acc1[i] = _mm512_setzero_ps();
  for (int s = 0; s < x.parts; ++s) {
    const float* a = x.part[s].a + r0 * x.part[s].ld;
    const std::int64_t ld = x.part[s].ld, k = x.part[s].k;
    for (std::int64_t kk = 0; kk < k; ++kk, b += 32) {
      const __m512 b0 = _mm512_loadu_ps(b), b1 = _mm512_loadu_ps(b + 16);
      for (int i = 0; i < ROWS; ++i) {
        const __m512 ai = _mm512_set1_ps(a[i * ld + kk]);
        acc0[i] = _mm512_fmadd_ps(ai, b0, acc0[i]);
        acc1[i] = _mm512_fmadd_ps(ai, b1, acc1[i]);
      }
    }
  }
  const __mmask16 m0 = static_cast<__mmask16>(nc >= 16 ? 0xffff : (1u << nc) - 1);
  const __mmask16 m1 = static_cast<__mmask16>(nc >= 32 ? 0xffff : nc <= 16 ? 0 : (1u << (nc - 16)) - 1);
  const __m512 bias0 = bias ? _mm512_maskz_loadu_ps(m0, bias + c0) : _mm512_setzero_ps();
  const __m512 bias1 = bias ? _mm512_maskz_loadu_ps(m1, bias + c0 + 16) : _mm512_setzero_ps();
  for (int i = 0; i < ROWS; ++i) {
    float* yr = y + (r0 + i) * ldy + c0;
    __m512 v0 = _mm512_add_ps(acc0[i], bias0), v1 = _mm512_add_ps(acc1[i], bias1);
    if (ep == Epilogue::kAdd) {
      v0 = _mm512_add_ps(_mm512_maskz_loadu_ps(m0, yr), v0);
      v1 = _mm512_add_ps(_mm512_maskz_loadu_ps(m1, yr + 16), v1);
    } else if (ep == Epilogue::kGelu) {
      v0 = gelu_ps(v0);
      v1 = gelu_ps(v1);
    }
    _mm512_mask_storeu_ps(yr, m0, v0);
    _mm512_mask_storeu_ps(yr + 16, m1, v1);
  }
}
#elif defined(__AVX2__) && defined(__FMA__)
// rows x 16 tile (AVX2): as above with ymm registers; the bias and the edge columns through masked loads and
// stores, GELU in registers. The K loop runs in avx2_k_loop on its own local copies of the accumulators:
// written inline in tile(), GCC 12 kept the accumulator arrays in memory and stored all 12 of them on every k
// step (found in its assembly), which capped the kernel at one FMA per cycle, half this ISA's rate.
inline __m256i avx2_lane_mask(int n) {  // lanes 0 .. n-1 set (n in 0..8)
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  return _mm256_cmpgt_epi32(_mm256_set1_epi32(n), lane);
}
// acc{0,1}[i] += sum_k a[i, k] b[k, 0..16) over one left operand; advances b past its k panel rows.
template <int ROWS>
__attribute__((always_inline)) inline void avx2_k_loop(const float* a, std::int64_t ld, std::int64_t k,
                                                       const float*& b, __m256 (&acc0)[ROWS],
                                                       __m256 (&acc1)[ROWS]) {
  __m256 c0[ROWS], c1[ROWS];
  for (int i = 0; i < ROWS; ++i) c0[i] = acc0[i], c1[i] = acc1[i];
  for (std::int64_t kk = 0; kk < k; ++kk, b += 16) {
    const __m256 b0 = _mm256_loadu_ps(b), b1 = _mm256_loadu_ps(b + 8);
    for (int i = 0; i < ROWS; ++i) {
      const __m256 ai = _mm256_broadcast_ss(a + i * ld + kk);
      c0[i] = _mm256_fmadd_ps(ai, b0, c0[i]);
      c1[i] = _mm256_fmadd_ps(ai, b1, c1[i]);
    }
  }
  for (int i = 0; i < ROWS; ++i) acc0[i] = c0[i], acc1[i] = c1[i];
}
template <int ROWS>
void tile(const Lhs& x, std::int64_t r0, const float* b, const float* bias, std::int64_t c0, int nc, float* y,
          std::int64_t ldy, Epilogue ep) {
  __m256 acc0[ROWS], acc1[ROWS];
  for (int i = 0; i < ROWS; ++i) acc0[i] = acc1[i] = _mm256_setzero_ps();
  for (int s = 0; s < x.parts; ++s)
    avx2_k_loop<ROWS>(x.part[s].a + r0 * x.part[s].ld, x.part[s].ld, x.part[s].k, b, acc0, acc1);
  const __m256i m0 = avx2_lane_mask(std::min(nc, 8)), m1 = avx2_lane_mask(std::max(0, nc - 8));
  const __m256 bias0 = bias ? _mm256_maskload_ps(bias + c0, m0) : _mm256_setzero_ps();
  const __m256 bias1 = bias ? _mm256_maskload_ps(bias + c0 + 8, m1) : _mm256_setzero_ps();
  for (int i = 0; i < ROWS; ++i) {
    float* yr = y + (r0 + i) * ldy + c0;
    __m256 v0 = _mm256_add_ps(acc0[i], bias0), v1 = _mm256_add_ps(acc1[i], bias1);
    if (ep == Epilogue::kGelu) {
      v0 = gelu_ps(v0);
      v1 = gelu_ps(v1);
    } else if (ep == Epilogue::kAdd) {
      v0 = _mm256_add_ps(_mm256_maskload_ps(yr, m0), v0);
      v1 = _mm256_add_ps(_mm256_maskload_ps(yr + 8, m1), v1);
    }
    _mm256_maskstore_ps(yr, m0, v0);
    _mm256_maskstore_ps(yr + 8, m1, v1);
  }
}
#else
// rows x 16 tile, portable: the same loop structure in plain C++ (the compiler vectorises the j loops).
template <int ROWS>
void tile(const Lhs& x, std::int64_t r0, const float* b, const float* bias, std::int64_t c0, int nc, float* y,
          std::int64_t ldy, Epilogue ep) {
  float acc[ROWS][kPanel] = {};
  for (int s = 0; s < x.parts; ++s) {
    const float* a = x.part[s].a + r0 * x.part[s].ld;
    const std::int64_t ld = x.part[s].ld, k = x.part[s].k;
    for (std::int64_t kk = 0; kk < k; ++kk, b += kPanel)
      for (int i = 0; i < ROWS; ++i)
        for (int j = 0; j < kPanel; ++j) acc[i][j] += a[i * ld + kk] * b[j];
  }
  for (int i = 0; i < ROWS; ++i) {
    for (int j = 0; j < nc; ++j) acc[i][j] += bias ? bias[c0 + j] : 0.0f;
    finish_row(y + (r0 + i) * ldy + c0, acc[i], nc, ep);
  }
}
#endif

// One tile of `rows` (1..kMaxRows) rows: dispatches to the instantiation with that many accumulator rows.
template <int ROWS = kMaxRows>
void tile_rows(int rows, const Lhs& x, std::int64_t r0, const float* b, const float* bias, std::int64_t c0, int nc,
               float* y, std::int64_t ldy, Epilogue ep) {
  if constexpr (ROWS > 1) {
    if (rows < ROWS) return tile_rows<ROWS - 1>(rows, x, r0, b, bias, c0, nc, y, ldy, ep);
  }
  tile<ROWS>(x, r0, b, bias, c0, nc, y, ldy, ep);
}

// One product y [m, n] = epilogue(x B + bias), cut into tiles (row block, panel). Row blocks: ceil(m / kMaxRows)
// blocks of near-equal size (18 rows: 2 x 9, not 12 + 6), so no block runs a short, latency-bound tile.
struct Job {
  Lhs x;
  std::int64_t m = 0;
  PanelsView b;
  const float* bias = nullptr;
  float* y = nullptr;
  std::int64_t ldy = 0;
  Epilogue ep = Epilogue::kStore;

  std::int64_t blocks() const { return (m + kMaxRows - 1) / kMaxRows; }
  std::int64_t panels() const { return (b.n + kPanel - 1) / kPanel; }
  void tile(std::int64_t rb, std::int64_t p) const {
    const std::int64_t nb = blocks(), r0 = rb * m / nb, rows = (rb + 1) * m / nb - r0, c0 = p * kPanel;
    tile_rows(static_cast<int>(rows), x, r0, b.data + p * b.k * kPanel, bias, c0,
              static_cast<int>(std::min<std::int64_t>(kPanel, b.n - c0)), y, ldy, ep);
  }
  // Every row block of panel p (the unit a team claims: the panel stays in L1 across its row blocks).
  void panel(std::int64_t p) const {
    for (std::int64_t rb = 0, nb = blocks(); rb < nb; ++rb) tile(rb, p);
  }
  // Share tid of nt of the tiles: a contiguous range of panels when there are few row blocks (the 18-token
  // denoiser's 2 blocks could not feed 2 threads evenly), of row blocks otherwise (the 196-frame decoder).
  // By rows, the panels go in groups of about kGroupBytes: each row block runs the group's panels (its rows
  // stay in L1), and the group stays in L2 across the row blocks, so B streams from L3 once per group instead
  // of once per row block (a 256 x 1024 weight is 1 MB, twice a Zen 3 core's L2).
  void share(int tid, int nt) const {
    const std::int64_t nb = blocks(), np = panels();
    const bool by_rows = nb >= 4 * nt;
    const std::int64_t units = by_rows ? nb : np, u0 = tid * units / nt, u1 = (tid + 1) * units / nt;
    if (!by_rows) {
      for (std::int64_t rb = 0; rb < nb; ++rb)
        for (std::int64_t p = u0; p < u1; ++p) tile(rb, p);
      return;
    }
    const std::int64_t group = std::max<std::int64_t>(1, kGroupBytes / (std::max<std::int64_t>(1, b.k) * kPanel * 4));
    for (std::int64_t p0 = 0; p0 < np; p0 += group)
      for (std::int64_t rb = u0; rb < u1; ++rb)
        for (std::int64_t p = p0, p1 = std::min(np, p0 + group); p < p1; ++p) tile(rb, p);
  }
  static constexpr std::int64_t kGroupBytes = 192 * 1024;
};

// Pause in a spin-wait loop (lets the sibling hyper-thread run; a no-op where there is none).
inline void spin_pause() {
#if defined(__SSE2__)
  _mm_pause();
#endif
}

// The threads of one parallel region working on a sequence of products that one of them (the driver) issues,
// e.g. the 18-token skip transformer: the driver runs the stack; for each large product it publishes a Job,
// and the driver and the helpers claim its panels (Job::panel) one at a time from an atomic counter until none
// is left.
// Unlike one parallel region per product there is no fork and no barrier: a helper that is descheduled (a
// loaded machine) simply claims nothing and the driver runs every tile itself, instead of waiting for it.
//
// The claim word packs (job sequence number << 40 | panel count << 20 | next panel); a claim is a CAS on it, so
// a thread reads the Job only after claiming one of its panels, and the driver rewrites the Job only after all
// of them are done: no thread ever reads a Job that is being written.
class TileTeam {
 public:
  static constexpr std::int64_t kMaxPanels = (std::int64_t{1} << 20) - 1;

  // Driver: runs `job` with the helpers; returns when every panel is done. job.panels() <= kMaxPanels.
  void run(const Job& job) {
    const auto panels = static_cast<std::uint64_t>(job.panels());
    job_ = job;
    done_.store(0, std::memory_order_relaxed);
    claim_.store((++seq_ << 40) | (panels << 20), std::memory_order_release);
    while (claim_one()) {
    }
    while (done_.load(std::memory_order_acquire) < panels) spin_pause();  // a panel a helper is finishing
  }
  // Helpers: claim panels until the driver calls stop(); spin briefly when idle, then yield the core.
  void help() {
    int idle = 0;
    while (!stop_.load(std::memory_order_acquire)) {
      if (claim_one()) {
        idle = 0;
      } else if (++idle < kSpins) {
        spin_pause();
      } else {
        std::this_thread::yield();
      }
    }
  }
  // Driver: releases the helpers (after its last run()).
  void stop() { stop_.store(true, std::memory_order_release); }

 private:
  static constexpr int kSpins = 4096;
  static constexpr std::uint64_t kField = (std::uint64_t{1} << 20) - 1;

  // Claims and runs one panel of the current job; false when none is left.
  bool claim_one() {
    std::uint64_t c = claim_.load(std::memory_order_acquire);
    while ((c & kField) < ((c >> 20) & kField)) {
      if (claim_.compare_exchange_weak(c, c + 1, std::memory_order_acq_rel, std::memory_order_acquire)) {
        job_.panel(static_cast<std::int64_t>(c & kField));
        done_.fetch_add(1, std::memory_order_release);
        return true;
      }
    }
    return false;
  }

  alignas(64) std::atomic<std::uint64_t> claim_{0};
  alignas(64) std::atomic<std::uint64_t> done_{0};
  alignas(64) std::atomic<bool> stop_{false};
  Job job_;
  std::uint64_t seq_ = 0;  // driver only
};

// The team the calling thread drives (TeamScope), or null.
inline thread_local TileTeam* driven_team = nullptr;

// Products under these FLOP counts stay on the calling thread: a parallel region costs a few microseconds of
// fork / barrier (more than half of a product this small); publishing to a team costs well under one.
inline constexpr double kParallelFlops = 4.0e6, kTeamFlops = 0.5e6;

// Runs a product: on the driven team, or split between the threads of a parallel region of its own (each
// thread takes Job::share), or on the calling thread.
inline void run(const Job& job) {
  const double flops = 2.0 * static_cast<double>(job.m) * static_cast<double>(job.b.k) * static_cast<double>(job.b.n);
  if (driven_team && flops >= kTeamFlops && job.panels() <= TileTeam::kMaxPanels) {
    driven_team->run(job);
    return;
  }
  const int nt = flops >= kParallelFlops ? available_threads() : 1;
#ifdef _OPENMP
  if (nt > 1) {
#pragma omp parallel num_threads(nt)
    job.share(omp_get_thread_num(), omp_get_num_threads());
    return;
  }
#endif
  job.share(0, 1);
}

}  // namespace gemm_detail

/// y [m, b.n] (row stride ldy) = epilogue(x B + bias) for x [m, b.k] (row-major, stride x.ld) and packed B;
/// bias (nullable) has b.n entries. Threads (gemm_detail::run): the team of with_product_team for products of
/// at least 0.5 MFLOP; otherwise, outside a parallel region and serial(), a region of its own for products of at
/// least 4 MFLOP; else the calling thread. y must not overlap x.
inline void gemm_packed(const RowsView& x, std::int64_t m, const PanelsView& b, const float* bias, float* y,
                        std::int64_t ldy, Epilogue ep = Epilogue::kStore) {
  BPC_CHECK(x.k == b.k, "gemm_packed: left operand has ", x.k, " columns, the packed operand ", b.k, " rows");
  gemm_detail::Job job;
  job.x.part[0] = x;
  job.m = m;
  job.b = b;
  job.bias = bias;
  job.y = y;
  job.ldy = ldy;
  job.ep = ep;
  gemm_detail::run(job);
}

/// As gemm_packed for the left operand cat(x0, x1) along columns (x0 [m, k0], x1 [m, k1], k0 + k1 = b.k),
/// without forming it: one FMA chain over x0's K range then x1's, the same as on the concatenation.
inline void gemm_packed_concat(const RowsView& x0, const RowsView& x1, std::int64_t m, const PanelsView& b,
                               const float* bias, float* y, std::int64_t ldy, Epilogue ep = Epilogue::kStore) {
  BPC_CHECK(x0.k + x1.k == b.k, "gemm_packed_concat: left operands have ", x0.k, " + ", x1.k,
            " columns, the packed operand ", b.k, " rows");
  gemm_detail::Job job;
  job.x.part[0] = x0;
  job.x.part[1] = x1;
  job.x.parts = 2;
  job.m = m;
  job.b = b;
  job.bias = bias;
  job.y = y;
  job.ldy = ldy;
  job.ep = ep;
  gemm_detail::run(job);
}

/// Runs f() on this thread with `threads` - 1 more threads helping with its large products (one parallel region
/// for all of f instead of one per product; gemm_detail::TileTeam): thread 0 runs f, the others claim panels of
/// each product f issues until f returns. For a sequence of products too small to split any other way (the
/// 18-token skip transformer). f must not throw (validate first); with threads <= 1 it just runs f.
template <class F>
void with_product_team(int threads, F&& f) {
#ifdef _OPENMP
  if (threads > 1) {
    gemm_detail::TileTeam team;
#pragma omp parallel num_threads(threads)
    {
      if (omp_get_thread_num() == 0) {
        gemm_detail::driven_team = &team;
        f();
        gemm_detail::driven_team = nullptr;
        team.stop();
      } else {
        team.help();
      }
    }
    return;
  }
#endif
  f();
}

/// The row-major view of a matrix or a block of one (MatRef binds both without copying).
inline RowsView rows_of(const MatRef& x) { return {x.data(), x.outerStride(), x.cols()}; }

}  // namespace bpc::nn
