// tests/malloc_count.hpp - heap-allocation counting for the "allocates nothing after the first call" tests:
// with glibc, malloc is interposed (every heap allocation, Eigen's included, goes through it) and counted while
// count_mallocs runs its function. Not under ASan / TSan, which replace malloc themselves: interposing it there
// crashes the sanitizer's start-up (it calls malloc before this binary's globals exist) and would hide every
// allocation from it; kCountMallocs is then false and the allocation tests skip.
//
// Include from exactly one source file of a test binary (it defines malloc).
#pragma once

#include <atomic>
#include <cstddef>

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define BPC_COUNT_MALLOC 0
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define BPC_COUNT_MALLOC 0
#endif
#endif
#if !defined(BPC_COUNT_MALLOC) && defined(__GLIBC__)
#define BPC_COUNT_MALLOC 1
#endif
#ifndef BPC_COUNT_MALLOC
#define BPC_COUNT_MALLOC 0
#endif

namespace bpc::test {
inline std::atomic<bool> g_counting{false};
inline std::atomic<long> g_mallocs{0};
/// Whether count_mallocs counts (false under sanitizers and without glibc: tests that need it skip).
constexpr bool kCountMallocs = BPC_COUNT_MALLOC != 0;

/// Heap allocations made by f() (0 when !kCountMallocs).
template <class F>
long count_mallocs(F&& f) {
  g_mallocs = 0;
  g_counting = true;
  f();
  g_counting = false;
  return g_mallocs.load();
}
}  // namespace bpc::test

#if BPC_COUNT_MALLOC
extern "C" void* __libc_malloc(std::size_t);
extern "C" void* malloc(std::size_t n) noexcept {
  if (bpc::test::g_counting.load(std::memory_order_relaxed)) bpc::test::g_mallocs.fetch_add(1, std::memory_order_relaxed);
  return __libc_malloc(n);
}
#endif
