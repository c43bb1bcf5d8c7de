// src/shared/alloc_wrap.cpp - the allocator hook of the shared library (bpc_set_allocator, include/bpc/bpc.h).
//
// Linked into libbpc.so only, together with -Wl,--wrap=malloc,--wrap=free,--wrap=calloc,--wrap=realloc
// (CMakeLists.txt): the linker binds every call to those functions in bpc's own objects (above all Eigen's
// aligned_malloc / aligned_free, inlined into bpc's code: the storage of every matrix) to the __wrap_ functions
// here, and __real_malloc & co. to the C library's. Calls made inside other libraries (libstdc++'s operator new,
// libgomp, zlib) are not bound, and their blocks never reach these functions: bpc's code frees with free() only
// the blocks it took with malloc() (tests/test_packaging.cmake "exports" checks that libbpc.so imports no libc
// function that returns a block for the caller to free()).
//
// Every block carries a 16-byte header before the pointer handed out: the allocator it came from and its size.
// free() returns a block to that allocator, so the hook can change while blocks are alive; realloc() of a block of
// the current allocator that is malloc itself stays a real realloc.
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "bpc/bpc.h"

extern "C" {
void* __real_malloc(size_t size);
void __real_free(void* ptr);
void* __real_realloc(void* ptr, size_t size);
}

namespace {

struct Allocator {
  bpc_alloc_fn alloc;  // NULL: the C library's malloc / free
  bpc_free_fn free;
  void* user;
  const Allocator* next;  // every installed allocator, newest first (g_installed)
};

struct alignas(16) Header {
  const Allocator* allocator;
  size_t size;
};
static_assert(sizeof(Header) == 16, "the header keeps malloc's 16-byte alignment");

constexpr Allocator kSystem{nullptr, nullptr, nullptr, nullptr};
std::atomic<const Allocator*> g_current{&kSystem};
// The records of every allocator ever installed: never freed (blocks may outlive a switch), reachable from here
// (no leak for LeakSanitizer), and reused when the same functions and user are installed again.
std::atomic<const Allocator*> g_installed{nullptr};

Header* header_of(void* p) { return reinterpret_cast<Header*>(static_cast<char*>(p) - sizeof(Header)); }

void* take(size_t size) {
  if (size > SIZE_MAX - sizeof(Header)) return nullptr;
  const Allocator* a = g_current.load(std::memory_order_acquire);
  void* b = a->alloc ? a->alloc(size + sizeof(Header), a->user) : __real_malloc(size + sizeof(Header));
  if (!b) return nullptr;
  Header* h = static_cast<Header*>(b);
  h->allocator = a;
  h->size = size;
  return h + 1;
}

void give_back(void* p) {
  if (!p) return;
  Header* h = header_of(p);
  const Allocator* a = h->allocator;
  if (a->alloc)
    a->free(h, a->user);
  else
    __real_free(h);
}

}  // namespace

extern "C" {

__attribute__((visibility("hidden"))) void* __wrap_malloc(size_t size) { return take(size); }

__attribute__((visibility("hidden"))) void __wrap_free(void* ptr) { give_back(ptr); }

__attribute__((visibility("hidden"))) void* __wrap_calloc(size_t n, size_t size) {
  if (size && n > SIZE_MAX / size) return nullptr;
  void* p = take(n * size);
  if (p) std::memset(p, 0, n * size);
  return p;
}

__attribute__((visibility("hidden"))) void* __wrap_realloc(void* ptr, size_t size) {
  if (!ptr) return take(size);
  if (size == 0) {  // as glibc: frees and returns NULL
    give_back(ptr);
    return nullptr;
  }
  Header* h = header_of(ptr);
  if (h->allocator == &kSystem && g_current.load(std::memory_order_acquire) == &kSystem) {
    if (size > SIZE_MAX - sizeof(Header)) return nullptr;
    void* b = __real_realloc(h, size + sizeof(Header));
    if (!b) return nullptr;
    static_cast<Header*>(b)->size = size;
    return static_cast<Header*>(b) + 1;
  }
  void* q = take(size);
  if (!q) return nullptr;  // the old block stays valid, as realloc's
  std::memcpy(q, ptr, h->size < size ? h->size : size);
  give_back(ptr);
  return q;
}

// bpc_set_allocator's installer (src/bpc_c_api.cpp has checked the arguments). An allocator record is never
// freed: blocks taken through it may outlive the next call.
__attribute__((visibility("hidden"))) int bpc_detail_install_allocator(bpc_alloc_fn alloc, bpc_free_fn free_fn,
                                                                       void* user) {
  if (!alloc) {
    g_current.store(&kSystem, std::memory_order_release);
    return 0;
  }
  const Allocator* head = g_installed.load(std::memory_order_acquire);
  for (const Allocator* r = head; r; r = r->next)
    if (r->alloc == alloc && r->free == free_fn && r->user == user) {
      g_current.store(r, std::memory_order_release);
      return 0;
    }
  void* mem = __real_malloc(sizeof(Allocator));
  if (!mem) return 1;
  Allocator* a = static_cast<Allocator*>(mem);
  a->alloc = alloc;
  a->free = free_fn;
  a->user = user;
  a->next = head;
  while (!g_installed.compare_exchange_weak(head, a, std::memory_order_acq_rel)) a->next = head;
  g_current.store(a, std::memory_order_release);
  return 0;
}

}  // extern "C"
