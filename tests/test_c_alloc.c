/* tests/test_c_alloc.c - the allocator hook bpc_set_allocator (issue #13) from C89, with counting allocators.
 * Linked against the shared libbpc.so (BPC_EXPECT_STATIC undefined): the model's weights, the context's
 * buffers and the motion come through the hook and every block goes back to the allocator it came from; a
 * failing allocator makes bpc_model_load fail with BPC_ERR_OUT_OF_MEMORY and leak nothing. Linked against the
 * static libbpc.a (BPC_EXPECT_STATIC=1): the hook is refused with BPC_ERR_UNSUPPORTED and a message naming the
 * static library. Single-threaded (bpc_context_set_threads 1), so the counters need no lock. */
#include "bpc/bpc.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "c_check.h"

typedef struct counter {
  long allocs, frees, fail_at; /* fail_at > 0: the fail_at-th allocation returns NULL */
  size_t live, peak;
} counter;

/* Each block: a 16-byte header with its size, so that free can count the live bytes. */
static void* count_alloc(size_t n, void* user) {
  counter* c = (counter*)user;
  unsigned char* b;
  ++c->allocs;
  if (c->fail_at > 0 && c->allocs >= c->fail_at) return NULL;
  b = (unsigned char*)malloc(n + 16);
  if (!b) return NULL;
  memcpy(b, &n, sizeof n);
  c->live += n;
  if (c->live > c->peak) c->peak = c->live;
  return b + 16;
}

static void count_free(void* p, void* user) {
  counter* c = (counter*)user;
  unsigned char* b = (unsigned char*)p - 16;
  size_t n;
  memcpy(&n, b, sizeof n);
  ++c->frees;
  c->live -= n;
  free(b);
}

static void reset(counter* c) { memset(c, 0, sizeof *c); }

static int generate(bpc_context* ctx) {
  bpc_generate_params p = bpc_generate_default_params();
  p.text = "a person waves with the right hand";
  p.n_frames = 40;
  p.seed = 3;
  return bpc_generate(ctx, &p) == BPC_OK && bpc_motion_frames(ctx) == 40;
}

int main(void) {
  const char* dir = BPC_DATA_DIR "/test_model";
  counter a, b;
  bpc_model* model = NULL;
  bpc_context* ctx = NULL;
  bpc_status s;
  size_t after_load = 0;
  reset(&a);
  reset(&b);

  /* one function without the other */
  CHECK(bpc_set_allocator(count_alloc, NULL, &a) == BPC_ERR_INVALID_ARGUMENT);
  CHECK(strstr(bpc_last_error(), "free_fn is NULL") != NULL);
  CHECK(bpc_set_allocator(NULL, count_free, &a) == BPC_ERR_INVALID_ARGUMENT);
  CHECK(strstr(bpc_last_error(), "alloc is NULL") != NULL);
  CHECK(bpc_set_allocator(NULL, NULL, NULL) == BPC_OK); /* the default, in either flavour */
  (void)after_load;

#ifdef BPC_EXPECT_STATIC
  s = bpc_set_allocator(count_alloc, count_free, &a);
  CHECK(s == BPC_ERR_UNSUPPORTED);
  CHECK(strstr(bpc_last_error(), "static library") != NULL);
  CHECK(bpc_model_load(dir, &model) == BPC_OK);
  CHECK(bpc_context_create(model, &ctx) == BPC_OK);
  CHECK(generate(ctx));
  CHECK(a.allocs == 0);
  bpc_context_free(ctx);
  bpc_model_free(model);
#else
  /* every block of a model, its context and a motion comes through the hook and goes back */
  CHECK(bpc_set_allocator(count_alloc, count_free, &a) == BPC_OK);
  CHECK(bpc_model_load(dir, &model) == BPC_OK);
  after_load = a.live;
  CHECK(a.allocs > 50);
  CHECK(after_load > 64 * 1024); /* the weights (test model: ~130 k floats) */
  CHECK(bpc_context_create(model, &ctx) == BPC_OK);
  CHECK(bpc_context_set_threads(ctx, 1) == BPC_OK);
  CHECK(generate(ctx));
  CHECK(a.live > after_load); /* workspaces, the motion */
  bpc_context_free(ctx);
  bpc_model_free(model);
  CHECK(a.live == 0);
  CHECK(a.allocs == a.frees);
  printf("allocator hook: %ld blocks, peak %lu bytes, all returned\n", a.allocs, (unsigned long)a.peak);

  /* changing the hook while blocks are alive: each block goes back to its own allocator */
  reset(&a);
  CHECK(bpc_set_allocator(count_alloc, count_free, &a) == BPC_OK);
  CHECK(bpc_model_load(dir, &model) == BPC_OK);
  CHECK(bpc_set_allocator(count_alloc, count_free, &b) == BPC_OK);
  CHECK(bpc_context_create(model, &ctx) == BPC_OK);
  CHECK(bpc_context_set_threads(ctx, 1) == BPC_OK);
  CHECK(generate(ctx));
  CHECK(b.allocs > 0);
  bpc_model_free(model); /* the context still shares the weights */
  CHECK(a.live > 0);
  bpc_context_free(ctx);
  CHECK(a.live == 0 && a.allocs == a.frees);
  CHECK(b.live == 0 && b.allocs == b.frees);

  /* an allocator that runs out: the load fails cleanly, nothing leaks */
  reset(&a);
  a.fail_at = 20;
  CHECK(bpc_set_allocator(count_alloc, count_free, &a) == BPC_OK);
  model = (bpc_model*)&a; /* must be set to NULL on failure */
  s = bpc_model_load(dir, &model);
  CHECK(s == BPC_ERR_OUT_OF_MEMORY);
  CHECK(model == NULL);
  CHECK(a.live == 0);

  /* back to malloc / free: the counters stay as they are */
  reset(&a);
  CHECK(bpc_set_allocator(NULL, NULL, NULL) == BPC_OK);
  CHECK(bpc_model_load(dir, &model) == BPC_OK);
  CHECK(bpc_context_create(model, &ctx) == BPC_OK);
  CHECK(generate(ctx));
  bpc_context_free(ctx);
  bpc_model_free(model);
  CHECK(a.allocs == 0 && a.frees == 0);
#endif
  if (g_failures) fprintf(stderr, "%d check(s) failed\n", g_failures);
  return g_failures != 0;
}
