// bpc/nn/parallel.hpp - how bpc uses OpenMP: few, coarse parallel regions.
//
// Eigen's own multi-threaded GEMM opens a parallel region (and allocates its blocking buffers) per product and
// synchronises several times inside it; on a loaded 2-core machine every one of those barriers can wait for a
// descheduled thread. bpc instead splits whole stacks by rows (SkipTransformer) or by independent items (phase
// windows, heads), or runs a short stack on one thread with the others helping with its large products
// (with_product_team, nn/gemm.hpp: no barrier per product); outside such a region, bpc's own GEMM splits a
// large product's independent output tiles between the threads in one region per product (small products
// stay on the calling thread).
// Inside a region everything runs on its thread (available_threads() is 1 there). `serial(f)` runs f with this
// thread's OpenMP thread count set to 1 (this thread's ICV, restored after), so neither bpc's GEMM nor the
// remaining Eigen products inside fork.
#pragma once

#ifdef _OPENMP
#include <omp.h>
#endif


namespace bpc::nn {

/// Threads a top-level parallel region may use now: omp_get_max_threads(), or 1 inside an active region.
inline int available_threads() {
#ifdef _OPENMP
  return omp_in_parallel() ? 1 : omp_get_max_threads();
#else
  return 1;
#endif
}

/// Runs f() with Eigen's products single-threaded: this thread's OpenMP thread count (nthreads ICV, which
/// Eigen reads through omp_get_max_threads) is 1 during f and restored afterwards, also when f throws. No
/// parallel region is opened (a one-thread team would cost a heap allocation once a larger team exists);
/// nested serial() calls and parallel regions inside f see one thread.
template <class F>
void serial(F&& f) {
#ifdef _OPENMP
  const int prev = omp_get_max_threads();
  if (prev == 1) {
    f();
    return;
  }
  struct Restore {
    int n;
    ~Restore() { omp_set_num_threads(n); }
  } restore{prev};
  omp_set_num_threads(1);
#endif
  f();
}

}  // namespace bpc::nn
