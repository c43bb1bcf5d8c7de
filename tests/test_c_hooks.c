/* tests/test_c_hooks.c - the engine hooks of the C API (issue #13) from C89 (-pedantic -Werror): skeleton query,
 * unknown words, thread count, progress / cancel, log callback, glTF / metres BVH writers, default model dir.
 * Run by ctest on data/test_model; exit status 0 = every check passed. */
#include "bpc/bpc.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "c_check.h"

typedef struct log_state {
  int errors, warnings, infos;
  char last[512];
} log_state;

static void on_log(bpc_log_level level, const char* message, void* user) {
  log_state* s = (log_state*)user;
  if (level == BPC_LOG_ERROR) ++s->errors;
  if (level == BPC_LOG_WARNING) ++s->warnings;
  if (level == BPC_LOG_INFO) ++s->infos;
  strncpy(s->last, message, sizeof s->last - 1);
  s->last[sizeof s->last - 1] = '\0';
}

typedef struct progress_state {
  int calls, last_step, total, stop_at;
} progress_state;

static int on_progress(int step, int total, void* user) {
  progress_state* s = (progress_state*)user;
  if (step != s->calls) ++g_failures, fprintf(stderr, "progress: step %d at call %d\n", step, s->calls);
  ++s->calls;
  s->last_step = step;
  s->total = total;
  return s->stop_at >= 0 && step >= s->stop_at;
}

static long file_size(const char* path) {
  long n;
  FILE* f = fopen(path, "rb");
  if (!f) return -1;
  fseek(f, 0, SEEK_END);
  n = ftell(f);
  fclose(f);
  return n;
}

int main(void) {
  bpc_model* model = NULL;
  bpc_context* ctx = NULL;
  bpc_model_info info;
  bpc_generate_params p;
  log_state logs;
  progress_state prog;
  int parents[64], n_words = -1, j, frames_before, errors_before;
  float offsets[3 * 64];
  char words[64], dir[1024];
  size_t size = 0;
  FILE* f;
  char magic[5];

  memset(&logs, 0, sizeof logs);
  bpc_set_log_callback(on_log, &logs);
  CHECK(bpc_model_load("/nonexistent/model", &model) == BPC_ERR_MODEL);
  CHECK(logs.errors == 1 && strstr(logs.last, "no model.json") != NULL);
  CHECK(bpc_model_load(BPC_DATA_DIR "/test_model", &model) == BPC_OK);
  CHECK(logs.infos == 1 && strstr(logs.last, "loaded model") != NULL);
  if (!model) return 1;
  CHECK(bpc_model_get_info(model, &info) == BPC_OK);
  CHECK(info.n_joints >= 2 && info.n_joints <= 64);

  /* skeleton: names, parents (root first, parents before children), offsets */
  CHECK(strcmp(bpc_model_joint_name(model, 0), "Hips") == 0);
  CHECK(bpc_model_joint_name(model, -1) == NULL && bpc_model_joint_name(model, info.n_joints) == NULL);
  CHECK(bpc_model_joint_name(NULL, 0) == NULL);
  CHECK(bpc_model_get_skeleton(model, parents, 64, offsets, 3 * 64) == BPC_OK);
  CHECK(parents[0] == -1);
  for (j = 1; j < info.n_joints; ++j) CHECK(parents[j] >= 0 && parents[j] < j);
  CHECK(offsets[1] > 0.5f && offsets[1] < 1.5f); /* the root's rest height, metres */
  CHECK(bpc_model_get_skeleton(model, parents, (size_t)info.n_joints - 1, NULL, 0) == BPC_ERR_BUFFER_TOO_SMALL);
  CHECK(bpc_model_get_skeleton(model, NULL, 0, offsets, 3) == BPC_ERR_BUFFER_TOO_SMALL);
  CHECK(bpc_model_get_skeleton(model, NULL, 0, NULL, 0) == BPC_OK);
  CHECK(bpc_model_get_skeleton(NULL, parents, 64, NULL, 0) == BPC_ERR_INVALID_ARGUMENT);

  /* unknown words */
  CHECK(bpc_text_unknown_words(model, "a person moonwalks and zorbles", words, sizeof words, &n_words, &size) == BPC_OK);
  CHECK(n_words == 2 && strcmp(words, "moonwalks zorbles") == 0 && size == strlen(words) + 1);
  CHECK(bpc_text_unknown_words(model, "a person waves", words, sizeof words, &n_words, NULL) == BPC_OK);
  CHECK(n_words == 0 && words[0] == '\0');
  CHECK(bpc_text_unknown_words(model, "a person moonwalks", NULL, 0, &n_words, &size) == BPC_OK);
  CHECK(n_words == 1 && size == 10);
  CHECK(bpc_text_unknown_words(model, "a person moonwalks", words, 4, NULL, &size) == BPC_ERR_BUFFER_TOO_SMALL);
  CHECK(size == 10);
  CHECK(bpc_text_unknown_words(model, "123 !!", words, sizeof words, NULL, NULL) == BPC_ERR_INVALID_ARGUMENT);
  CHECK(bpc_text_unknown_words(model, NULL, words, sizeof words, NULL, NULL) == BPC_ERR_INVALID_ARGUMENT);

  /* threads, progress, cancel */
  CHECK(bpc_context_create(model, &ctx) == BPC_OK);
  if (!ctx) return 1;
  CHECK(bpc_context_set_threads(ctx, -1) == BPC_ERR_INVALID_ARGUMENT);
  CHECK(bpc_context_set_threads(NULL, 1) == BPC_ERR_INVALID_ARGUMENT);
  CHECK(bpc_context_set_threads(ctx, 1) == BPC_OK);
  memset(&prog, 0, sizeof prog);
  prog.stop_at = -1;
  CHECK(bpc_context_set_progress(ctx, on_progress, &prog) == BPC_OK);
  p = bpc_generate_default_params();
  p.text = "a person moonwalks";
  p.n_frames = 12;
  p.sampler = BPC_SAMPLER_DDIM;
  p.steps = 3;
  logs.warnings = 0;
  CHECK(bpc_generate(ctx, &p) == BPC_OK);
  CHECK(prog.calls == 4 && prog.total == 3 && prog.last_step == 3);
  CHECK(logs.warnings == 1 && strstr(logs.last, "moonwalks") != NULL);
  frames_before = bpc_motion_frames(ctx);
  CHECK(frames_before == 12);
  memset(&prog, 0, sizeof prog);
  prog.stop_at = 1; /* stop before the second step */
  p.n_frames = 10;
  CHECK(bpc_generate(ctx, &p) == BPC_ERR_CANCELLED);
  CHECK(strstr(bpc_last_error(), "cancelled") != NULL);
  CHECK(strcmp(bpc_status_name(BPC_ERR_CANCELLED), "BPC_ERR_CANCELLED") == 0);
  CHECK(prog.calls == 2);
  CHECK(bpc_motion_frames(ctx) == frames_before); /* the previous motion survives */
  CHECK(bpc_context_set_progress(ctx, NULL, NULL) == BPC_OK);
  CHECK(bpc_context_set_threads(ctx, 2) == BPC_OK);
  CHECK(bpc_generate(ctx, &p) == BPC_OK);
  CHECK(bpc_motion_frames(ctx) == 10);

  /* writers */
  CHECK(bpc_write_gltf(ctx, "hooks.glb") == BPC_OK);
  f = fopen("hooks.glb", "rb");
  CHECK(f != NULL);
  if (f) {
    CHECK(fread(magic, 1, 4, f) == 4);
    magic[4] = '\0';
    CHECK(strcmp(magic, "glTF") == 0);
    fclose(f);
  }
  CHECK(bpc_write_gltf(ctx, "hooks.gltf") == BPC_OK);
  CHECK(file_size("hooks.gltf") > file_size("hooks.glb"));
  CHECK(bpc_write_gltf(ctx, "hooks.fbx") == BPC_ERR_INVALID_ARGUMENT);
  CHECK(strstr(bpc_last_error(), ".gltf or .glb") != NULL);
  CHECK(bpc_write_gltf(ctx, "/nonexistent/dir/x.glb") == BPC_ERR_IO);
  CHECK(bpc_write_bvh_units(ctx, "hooks_m.bvh", 1) == BPC_OK);
  CHECK(bpc_write_bvh(ctx, "hooks_cm.bvh") == BPC_OK);
  CHECK(file_size("hooks_m.bvh") > 0 && file_size("hooks_cm.bvh") > file_size("hooks_m.bvh") / 2);

  /* default model directory: the environment wins */
  CHECK(bpc_default_model_dir(NULL, 0) == BPC_ERR_INVALID_ARGUMENT);
  if (getenv("BPC_MODEL_DIR")) {
    CHECK(bpc_default_model_dir(dir, sizeof dir) == BPC_OK);
    CHECK(strcmp(dir, getenv("BPC_MODEL_DIR")) == 0);
    CHECK(bpc_default_model_dir(dir, 2) == BPC_ERR_BUFFER_TOO_SMALL);
  }

  bpc_context_free(ctx);
  bpc_model_free(model);
  errors_before = logs.errors;
  CHECK(errors_before >= 10); /* every failed call above was logged */
  bpc_set_log_callback(NULL, NULL);
  CHECK(bpc_model_load("/nonexistent/model", &model) == BPC_ERR_MODEL);
  CHECK(logs.errors == errors_before); /* nothing logged after removing the callback */
  if (g_failures) fprintf(stderr, "%d checks failed\n", g_failures);
  else printf("all engine-hook checks passed\n");
  return g_failures ? 1 : 0;
}
