/* examples/consumer_c/main.c - an engine-style C89 consumer of an installed bpc (C API, bpc/bpc.h):
 * finds the model (argv[1], else bpc_default_model_dir: $BPC_MODEL_DIR or PREFIX/share/bpc/model), maps the
 * model's skeleton (names, parents, rest offsets), reports unknown prompt words, generates 20 frames on one
 * thread with a progress callback and a log callback, and writes OUT_PREFIX.glb and OUT_PREFIX.bvh.
 *
 *   consumer_c [MODEL_DIR] [OUT_PREFIX]      exit status 0 on success
 */
#include <bpc/bpc.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void on_log(bpc_log_level level, const char* message, void* user) {
  int* warnings = (int*)user;
  if (level == BPC_LOG_WARNING) ++*warnings;
  fprintf(stderr, "[bpc %s] %s\n", level == BPC_LOG_ERROR ? "error" : level == BPC_LOG_WARNING ? "warning" : "info",
          message);
}

static int on_progress(int step, int total, void* user) {
  int* calls = (int*)user;
  ++*calls;
  printf("  step %d / %d\n", step, total);
  return 0; /* go on */
}

#define TRY(call)                                                                                  \
  do {                                                                                             \
    bpc_status s_ = (call);                                                                        \
    if (s_ != BPC_OK) {                                                                            \
      fprintf(stderr, "%s failed: %s: %s\n", #call, bpc_status_name(s_), bpc_last_error());        \
      return 1;                                                                                    \
    }                                                                                              \
  } while (0)

int main(int argc, char** argv) {
  char dir[4096], path[4096], unknown[256];
  const char* prefix = argc > 2 ? argv[2] : "consumer_c";
  bpc_model* model = NULL;
  bpc_context* ctx = NULL;
  bpc_model_info info;
  bpc_generate_params p;
  int parents[64], j, n_unknown = 0, warnings = 0, progress_calls = 0;
  float offsets[3 * 64];
  size_t need = 0;

  bpc_set_log_callback(on_log, &warnings);
  if (argc > 1) {
    strncpy(dir, argv[1], sizeof dir - 1);
    dir[sizeof dir - 1] = '\0';
  } else {
    TRY(bpc_default_model_dir(dir, sizeof dir));
  }
  printf("bpc %s, model %s\n", bpc_version(), dir);
  TRY(bpc_model_load(dir, &model));
  TRY(bpc_model_get_info(model, &info));
  if (info.n_joints > 64) {
    fprintf(stderr, "unexpected: %d joints\n", info.n_joints);
    return 1;
  }
  /* the skeleton an engine maps its bones to */
  TRY(bpc_model_get_skeleton(model, parents, 64, offsets, 3 * 64));
  for (j = 0; j < info.n_joints; ++j)
    printf("  joint %2d %-12s parent %2d offset %7.3f %7.3f %7.3f\n", j, bpc_model_joint_name(model, j), parents[j],
           offsets[3 * j], offsets[3 * j + 1], offsets[3 * j + 2]);

  p = bpc_generate_default_params();
  p.text = "a person zorbles and waves with the right hand";
  p.n_frames = 20 < info.max_frames ? 20 : info.max_frames;
  p.seed = 7;
  TRY(bpc_text_unknown_words(model, p.text, unknown, sizeof unknown, &n_unknown, &need));
  printf("unknown words (%d): %s\n", n_unknown, unknown);

  TRY(bpc_context_create(model, &ctx));
  TRY(bpc_context_set_threads(ctx, 1));
  TRY(bpc_context_set_progress(ctx, on_progress, &progress_calls));
  TRY(bpc_generate(ctx, &p));
  printf("generated %d frames (%d progress calls, %d warnings)\n", bpc_motion_frames(ctx), progress_calls, warnings);

  sprintf(path, "%.4000s.glb", prefix);
  TRY(bpc_write_gltf(ctx, path));
  sprintf(path, "%.4000s.bvh", prefix);
  TRY(bpc_write_bvh_units(ctx, path, 1));
  printf("wrote %s.glb and %s.bvh (metres)\n", prefix, prefix);

  bpc_context_free(ctx);
  bpc_model_free(model);
  bpc_set_log_callback(NULL, NULL);
  if (bpc_motion_frames(NULL) != 0 || n_unknown != 1 || strcmp(unknown, "zorbles") != 0 || warnings != 1 ||
      progress_calls < 2) {
    fprintf(stderr, "unexpected: %d unknown words '%s', %d warnings, %d progress calls\n", n_unknown, unknown,
            warnings, progress_calls);
    return 1;
  }
  return 0;
}
