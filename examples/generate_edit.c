/* examples/generate_edit.c - the edit loop of bpc through the C API:
 *   generate (text, seed) -> extract_phase -> edit (right arm amplitude x 1.5, legs frequency x 0.5,
 *   right arm shift + 0.125 cycle) -> generate again under phase control (same text, same seed); then the
 *   kinematic way: the original motion generated again and its right arm's amplitude edited in the motion
 *   itself (bpc_edit_motion; every other joint stays as generated).
 *
 *   generate_edit [MODEL_DIR] [OUT_PREFIX]     writes OUT_PREFIX.bvh (original), OUT_PREFIX_edited.bvh (phase
 *                                              control) and OUT_PREFIX_kinematic.bvh (kinematic edit)
 *
 * Exit status 0 on success; every failure prints bpc_last_error(). */
#include <stdio.h>
#include <stdlib.h>

#include "bpc/bpc.h"

#ifndef BPC_EXAMPLE_MODEL_DIR
#define BPC_EXAMPLE_MODEL_DIR "data/model"
#endif

#define TRY(call)                                                                   \
  do {                                                                              \
    bpc_status st_ = (call);                                                        \
    if (st_ != BPC_OK) {                                                            \
      fprintf(stderr, "%s failed: %s: %s\n", #call, bpc_status_name(st_), bpc_last_error()); \
      goto done;                                                                    \
    }                                                                               \
  } while (0)

/* Mean amplitude of one body part over frames and channels. */
static double mean_amplitude(const bpc_phase* p, int part) {
  double s = 0;
  int t, k;
  for (t = 0; t < p->n_frames; ++t)
    for (k = 0; k < p->n_channels; ++k) s += p->A[t * p->n_parts * p->n_channels + part * p->n_channels + k];
  return s / (p->n_frames * p->n_channels);
}

int main(int argc, char** argv) {
  const char* dir = argc > 1 ? argv[1] : BPC_EXAMPLE_MODEL_DIR;
  const char* prefix = argc > 2 ? argv[2] : "generate_edit";
  const char* edits[] = {"right_arm.A*=1.5", "legs.F*=0.5", "right_arm.S+=0.125"};
  char path[1024];
  int rc = 1, frames;
  size_t n;
  bpc_model* model = NULL;
  bpc_context* ctx = NULL;
  bpc_model_info info;
  bpc_generate_params p;
  bpc_phase ph = {0, 0, 0, NULL, NULL, NULL, NULL}, after = {0, 0, 0, NULL, NULL, NULL, NULL};

  printf("bpc %s, model %s\n", bpc_version(), dir);
  TRY(bpc_model_load(dir, &model));
  TRY(bpc_model_get_info(model, &info));
  TRY(bpc_context_create(model, &ctx));
  frames = info.max_frames < 60 ? info.max_frames / 2 : 60;

  /* 1. Generate. */
  p = bpc_generate_default_params();
  p.text = "a person waves with the right hand";
  p.n_frames = frames;
  p.seed = 7;
  TRY(bpc_generate(ctx, &p));
  snprintf(path, sizeof path, "%s.bvh", prefix);
  TRY(bpc_write_bvh(ctx, path));
  printf("generated %d frames -> %s\n", bpc_motion_frames(ctx), path);

  /* 2. Extract the phase of the generated motion (caller-owned buffers, sized by bpc_phase_size). */
  n = bpc_phase_size(model, frames);
  ph.A = (float*)malloc(n * sizeof(float)); ph.F = (float*)malloc(n * sizeof(float));
  ph.S = (float*)malloc(n * sizeof(float)); ph.B = (float*)malloc(n * sizeof(float));
  after.A = (float*)malloc(n * sizeof(float)); after.F = (float*)malloc(n * sizeof(float));
  after.S = (float*)malloc(n * sizeof(float)); after.B = (float*)malloc(n * sizeof(float));
  if (!ph.A || !ph.F || !ph.S || !ph.B || !after.A || !after.F || !after.S || !after.B) goto done;
  TRY(bpc_extract_phase(ctx, NULL, 0, 1, &ph));
  printf("phase: %d frames, %d parts x %d channels; right arm mean A %.4f\n", ph.n_frames, ph.n_parts, ph.n_channels,
         mean_amplitude(&ph, 1));

  /* 3 + 4. Edit and generate again: same text and seed, the edited phase as control. */
  p.control_phase = &ph;
  p.edits = edits;
  p.n_edits = 3;
  p.strength = 1.0;
  TRY(bpc_generate(ctx, &p));
  snprintf(path, sizeof path, "%s_edited.bvh", prefix);
  TRY(bpc_write_bvh(ctx, path));
  TRY(bpc_extract_phase(ctx, NULL, 0, 1, &after));
  printf("edited (%s, %s, %s) -> %s; right arm mean A %.4f (commanded x1.5 of %.4f)\n", edits[0], edits[1], edits[2],
         path, mean_amplitude(&after, 1), mean_amplitude(&ph, 1));

  /* 5. The kinematic edit mode: the original motion again (no control), its right arm edited in place. */
  p.control_phase = NULL;
  p.edits = NULL;
  p.n_edits = 0;
  p.strength = -1.0;
  TRY(bpc_generate(ctx, &p));
  TRY(bpc_edit_motion(ctx, edits, 1, NULL, 0));
  snprintf(path, sizeof path, "%s_kinematic.bvh", prefix);
  TRY(bpc_write_bvh(ctx, path));
  printf("kinematic %s -> %s (%d frames, the other joints as generated)\n", edits[0], path, bpc_motion_frames(ctx));
  rc = 0;

done:
  free(ph.A); free(ph.F); free(ph.S); free(ph.B);
  free(after.A); free(after.F); free(after.S); free(after.B);
  bpc_context_free(ctx);
  bpc_model_free(model);
  return rc;
}
