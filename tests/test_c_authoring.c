/* tests/test_c_authoring.c - issue 14 from C (C99): the word map (bpc_text_read, bpc_text_mappings, a text
 * without known words refused), "then" texts split (bpc_split_then), long motions (2,000 frames), text timelines
 * (bpc_timeline_segment) and the
 * continuation of a motion (prefix_features, also by a timeline) with the shipped model data/model, and their bad
 * input. */
#include <stdlib.h>
#include <string.h>

#include "c_check.h"

static int contains(const char* s, const char* part) { return strstr(s, part) != NULL; }

static int g_mapped_logged = 0;
static void on_log(bpc_log_level level, const char* message, void* user) {
  (void)user;
  if (level == BPC_LOG_INFO && contains(message, "mapped jogging -> jogs")) ++g_mapped_logged;
}

int main(void) {
  bpc_model* model = NULL;
  bpc_context* ctx = NULL;
  bpc_model_info info;
  char buf[256];
  int n_mapped = -1, n_known = -1, n = -1;
  size_t size = 0;
  bpc_generate_params p;
  bpc_timeline_segment tl[3];

  CHECK(bpc_model_load(BPC_DATA_DIR "/model", &model) == BPC_OK);
  if (!model) return 1;
  CHECK(bpc_model_get_info(model, &info) == BPC_OK);
  CHECK(info.max_frames == 196 && info.max_frames_windowed == 20000);
  CHECK(bpc_context_create(model, &ctx) == BPC_OK);

  /* the word map */
  CHECK(bpc_text_read(model, "A person jogging!", buf, sizeof buf, &n_mapped, &n_known, &size) == BPC_OK);
  CHECK(strcmp(buf, "a person jogs") == 0 && n_mapped == 1 && n_known == 3 && size == strlen(buf) + 1);
  CHECK(bpc_text_read(model, "a person jogs", buf, sizeof buf, &n_mapped, NULL, NULL) == BPC_OK);
  CHECK(strcmp(buf, "a person jogs") == 0 && n_mapped == 0); /* "jogs" is in the vocabulary */
  CHECK(bpc_text_mappings(model, "a person jogging, strolls qwerty", buf, sizeof buf, &n, &size) == BPC_OK);
  CHECK(strcmp(buf, "jogging->jogs strolls->walks") == 0 && n == 2);
  CHECK(bpc_text_mappings(model, "a person walks", buf, sizeof buf, &n, NULL) == BPC_OK);
  CHECK(strcmp(buf, "") == 0 && n == 0);
  CHECK(bpc_text_read(model, "qwerty", buf, sizeof buf, NULL, &n_known, NULL) == BPC_OK);
  CHECK(strcmp(buf, "<unk>") == 0 && n_known == 0);
  CHECK(bpc_text_mappings(model, "a person jogging", buf, 4, NULL, &size) == BPC_ERR_BUFFER_TOO_SMALL);
  CHECK(bpc_text_read(model, "123 !!", buf, sizeof buf, NULL, NULL, NULL) == BPC_ERR_INVALID_ARGUMENT);
  CHECK(bpc_text_read(NULL, "a", buf, sizeof buf, NULL, NULL, NULL) == BPC_ERR_INVALID_ARGUMENT);
  CHECK(bpc_text_mappings(model, NULL, buf, sizeof buf, NULL, NULL) == BPC_ERR_INVALID_ARGUMENT);

  /* "then" texts split into a timeline's texts */
  CHECK(bpc_split_then("A person walks forward and then waves.", buf, sizeof buf, &n, &size) == BPC_OK);
  CHECK(n == 2 && size == strlen("a person walks forward") + 1 + strlen("waves") + 1);
  CHECK(strcmp(buf, "a person walks forward") == 0 && strcmp(buf + strlen(buf) + 1, "waves") == 0);
  CHECK(bpc_split_then("a person waves", NULL, 0, &n, &size) == BPC_OK && n == 1 && size == strlen("a person waves") + 1);
  CHECK(bpc_split_then("123 !", buf, sizeof buf, &n, &size) == BPC_OK && n == 0 && size == 0);
  CHECK(bpc_split_then("walks then runs", buf, 5, &n, &size) == BPC_ERR_BUFFER_TOO_SMALL && size == 11);
  CHECK(bpc_split_then(NULL, buf, sizeof buf, &n, &size) == BPC_ERR_INVALID_ARGUMENT);

  bpc_set_log_callback(on_log, NULL);
  p = bpc_generate_default_params();
  p.text = "a person jogging";
  p.n_frames = 40;
  CHECK(bpc_generate(ctx, &p) == BPC_OK);
  CHECK(g_mapped_logged == 1);
  bpc_set_log_callback(NULL, NULL);
  p.text = "qwerty";
  CHECK(bpc_generate(ctx, &p) == BPC_ERR_INVALID_ARGUMENT);
  CHECK(contains(bpc_last_error(), "no word is known to the model (unknown: qwerty)"));
  CHECK(bpc_motion_frames(ctx) == 40); /* the previous motion stays */
  CHECK(bpc_embed(ctx, "qwerty", (float*)buf, 0) == BPC_ERR_INVALID_ARGUMENT);

  /* a long motion: 2,000 frames, window by window */
  p = bpc_generate_default_params();
  p.text = "a person walks forward";
  p.n_frames = 2000;
  p.seed = 3;
  CHECK(bpc_generate(ctx, &p) == BPC_OK);
  CHECK(bpc_motion_frames(ctx) == 2000);
  CHECK(bpc_output_size(ctx, BPC_OUTPUT_JOINTS) == (size_t)2000 * (size_t)info.n_joints * 3);
  p.n_frames = 20001;
  CHECK(bpc_generate(ctx, &p) == BPC_ERR_INVALID_ARGUMENT);
  CHECK(contains(bpc_last_error(), "n_frames 20001 is outside [1, 20000]"));
  p.n_frames = 500;
  p.overlap_frames = 150;
  CHECK(bpc_generate(ctx, &p) == BPC_ERR_INVALID_ARGUMENT);
  CHECK(contains(bpc_last_error(), "more than half a window"));
  p.overlap_frames = 0;

  /* a text timeline: walk, wave from 5 s, run from 8 s */
  tl[0].start_frame = 0;
  tl[0].text = "a person walks forward";
  tl[1].start_frame = 100;
  tl[1].text = "a person waves with the right hand";
  tl[2].start_frame = 160;
  tl[2].text = "a person runs";
  p = bpc_generate_default_params();
  p.timeline = tl;
  p.n_timeline = 3;
  p.n_frames = 260;
  p.transition_frames = 16;
  CHECK(bpc_generate(ctx, &p) == BPC_OK);
  CHECK(bpc_motion_frames(ctx) == 260);
  CHECK(bpc_write_bvh(ctx, "c_authoring_timeline.bvh") == BPC_OK);
  /* bad timelines */
  p.text = "a person walks";
  CHECK(bpc_generate(ctx, &p) == BPC_ERR_INVALID_ARGUMENT && contains(bpc_last_error(), "not both"));
  p.text = NULL;
  p.n_timeline = 0;
  CHECK(bpc_generate(ctx, &p) == BPC_ERR_INVALID_ARGUMENT && contains(bpc_last_error(), "n_timeline is 0"));
  p.n_timeline = 3;
  tl[1].text = NULL;
  CHECK(bpc_generate(ctx, &p) == BPC_ERR_INVALID_ARGUMENT && contains(bpc_last_error(), "timeline[1].text is NULL"));
  tl[1].text = "";
  CHECK(bpc_generate(ctx, &p) == BPC_ERR_INVALID_ARGUMENT && contains(bpc_last_error(), "empty text"));
  tl[1].text = "a person waves with the right hand";
  tl[0].start_frame = 5;
  CHECK(bpc_generate(ctx, &p) == BPC_ERR_INVALID_ARGUMENT && contains(bpc_last_error(), "must start at frame 0"));
  tl[0].start_frame = 0;
  tl[2].start_frame = 300;
  CHECK(bpc_generate(ctx, &p) == BPC_ERR_INVALID_ARGUMENT && contains(bpc_last_error(), "outside the motion [0, 260)"));
  tl[2].start_frame = 90;
  CHECK(bpc_generate(ctx, &p) == BPC_ERR_INVALID_ARGUMENT && contains(bpc_last_error(), "starts must increase"));
  tl[2].start_frame = 160;
  p.timeline = NULL;
  p.text = "a person walks";
  CHECK(bpc_generate(ctx, &p) == BPC_ERR_INVALID_ARGUMENT && contains(bpc_last_error(), "n_timeline is 3 but timeline is NULL"));
  CHECK(bpc_motion_frames(ctx) == 260); /* every failed call kept the timeline's motion */

  /* continuation: the timeline's motion as a BVH, continued to 400 frames */
  {
    int t = 0;
    float* pre;
    CHECK(bpc_load_bvh_features(model, "c_authoring_timeline.bvh", NULL, 0, &t) == BPC_OK);
    CHECK(t == 260);
    pre = (float*)malloc(sizeof(float) * (size_t)t * (size_t)info.n_features);
    CHECK(pre && bpc_load_bvh_features(model, "c_authoring_timeline.bvh", pre, (size_t)t * (size_t)info.n_features, &t) == BPC_OK);
    p = bpc_generate_default_params();
    p.text = "a person walks forward";
    p.prefix_features = pre;
    p.prefix_frames = t;
    p.n_frames = 400;
    CHECK(bpc_generate(ctx, &p) == BPC_OK);
    CHECK(bpc_motion_frames(ctx) == 400);
    p.n_frames = 200;
    CHECK(bpc_generate(ctx, &p) == BPC_ERR_INVALID_ARGUMENT && contains(bpc_last_error(), "must be larger"));
    p.prefix_features = NULL;
    CHECK(bpc_generate(ctx, &p) == BPC_ERR_INVALID_ARGUMENT &&
          contains(bpc_last_error(), "prefix_frames is 260 but prefix_features is NULL"));
    CHECK(bpc_motion_frames(ctx) == 400);
    /* continued by a timeline: segment 0 continues the prefix, segment 1 starts after it (frames count it) */
    p.prefix_features = pre;
    p.text = NULL;
    tl[0].start_frame = 0;
    tl[0].text = "a person walks forward";
    tl[1].start_frame = 300;
    tl[1].text = "a person runs";
    p.timeline = tl;
    p.n_timeline = 2;
    p.n_frames = 420;
    CHECK(bpc_generate(ctx, &p) == BPC_OK);
    CHECK(bpc_motion_frames(ctx) == 420);
    tl[1].start_frame = 264;
    CHECK(bpc_generate(ctx, &p) == BPC_ERR_INVALID_ARGUMENT && contains(bpc_last_error(), "inside the prefix (260 frames)"));
    CHECK(bpc_motion_frames(ctx) == 420);
    free(pre);
  }

  bpc_context_free(ctx);
  bpc_model_free(model);
  if (g_failures) fprintf(stderr, "%d checks failed\n", g_failures);
  return g_failures ? 1 : 0;
}
