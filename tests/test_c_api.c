/* tests/test_c_api.c - the C API (include/bpc/bpc.h) from C99: compiled with -std=c99 -Wall -Wextra -pedantic,
 * linked against the library, run by ctest on data/test_model. Exit status 0 = every check passed. */
#include "bpc/bpc.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "c_check.h"

/* Expects status `want` and a last-error message containing `part`. */
static void expect_status(bpc_status got, bpc_status want, const char* part, int line) {
  if (got != want) {
    fprintf(stderr, "line %d: expected %s, got %s (%s)\n", line, bpc_status_name(want), bpc_status_name(got),
            bpc_last_error());
    ++g_failures;
  } else if (part && !strstr(bpc_last_error(), part)) {
    fprintf(stderr, "line %d: message '%s' lacks '%s'\n", line, bpc_last_error(), part);
    ++g_failures;
  }
}
#define EXPECT_STATUS(call, want, part) expect_status((call), (want), (part), __LINE__)

int main(void) {
  bpc_model* model = NULL;
  bpc_context* ctx = NULL;
  bpc_model_info info;
  bpc_generate_params p;
  bpc_phase ph, edited;
  float *feats, *joints, *emb, *A, *F, *S, *B, *A2, *F2, *S2, *B2, *manifold;
  size_t nph, nman;
  const char* edits[3];
  bpc_edit es;
  int frames = 16, n_ref = 0;
  char bvh_path[512];

  printf("bpc %s\n", bpc_version());
  CHECK(strcmp(bpc_version(), "0.1.0") == 0);

  /* NULL arguments and bad directories are errors, never crashes. */
  EXPECT_STATUS(bpc_model_load(NULL, &model), BPC_ERR_INVALID_ARGUMENT, "dir is NULL");
  EXPECT_STATUS(bpc_model_load(BPC_DATA_DIR "/test_model", NULL), BPC_ERR_INVALID_ARGUMENT, "out is NULL");
  EXPECT_STATUS(bpc_model_load("/nonexistent/model", &model), BPC_ERR_MODEL, "no model.json");
  CHECK(model == NULL);
  EXPECT_STATUS(bpc_context_create(NULL, &ctx), BPC_ERR_INVALID_ARGUMENT, "model is NULL");
  EXPECT_STATUS(bpc_generate(NULL, NULL), BPC_ERR_INVALID_ARGUMENT, "ctx is NULL");
  EXPECT_STATUS(bpc_model_get_info(NULL, &info), BPC_ERR_INVALID_ARGUMENT, NULL);
  bpc_model_free(NULL);
  bpc_context_free(NULL);

  EXPECT_STATUS(bpc_model_load(BPC_DATA_DIR "/test_model", &model), BPC_OK, NULL);
  if (!model) return 1;
  EXPECT_STATUS(bpc_model_get_info(model, &info), BPC_OK, NULL);
  printf("model %s: %d features, %d joints, max %d frames, manifold %d\n", info.name, info.n_features, info.n_joints,
         info.max_frames, info.manifold_width);
  CHECK(info.n_features == 257 && info.n_joints == 21 && info.max_frames == 64);
  CHECK(info.has_lcm && info.has_ddim && info.has_flow && info.has_control_lcm && info.has_control_flow);
  CHECK(info.has_phase_extractor && info.phase_parts == 5 && info.phase_channels == 2 && info.manifold_width == 20);
  /* The test model's latent is n_latent tokens at every length (frames_per_token 0). */
  CHECK(info.frames_per_token == 0 && info.n_latent == 4 && info.latent_dim == 8);
  CHECK(bpc_noise_size(model, 8) == 32 && bpc_noise_size(model, 1) == 32 && bpc_noise_size(model, 0) == 0 &&
        bpc_noise_size(model, 65) == 0 && bpc_noise_size(NULL, 8) == 0);
  EXPECT_STATUS(bpc_context_create(model, NULL), BPC_ERR_INVALID_ARGUMENT, "out is NULL");
  EXPECT_STATUS(bpc_context_create(model, &ctx), BPC_OK, NULL);
  if (!ctx) return 1;

  /* No motion yet. */
  CHECK(bpc_motion_frames(ctx) == 0);
  CHECK(bpc_output_size(ctx, BPC_OUTPUT_FEATURES) == 0);
  EXPECT_STATUS(bpc_write_bvh(ctx, "/tmp/x.bvh"), BPC_ERR_NO_MOTION, "no motion");

  /* Generate. */
  p = bpc_generate_default_params();
  CHECK(p.n_frames == 120 && p.sampler == BPC_SAMPLER_LCM && p.steps == 0 && p.control_manifold == NULL);
  p.text = "a person waves with the right hand";
  p.n_frames = frames;
  p.seed = 11;
  p.steps = 2;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_OK, NULL);
  CHECK(bpc_motion_frames(ctx) == frames);
  CHECK(bpc_output_size(ctx, BPC_OUTPUT_FEATURES) == (size_t)frames * 257);
  CHECK(bpc_output_size(ctx, BPC_OUTPUT_JOINTS) == (size_t)frames * 21 * 3);
  CHECK(bpc_output_size(ctx, BPC_OUTPUT_ROTATIONS) == (size_t)frames * 21 * 4);
  feats = (float*)malloc(sizeof(float) * bpc_output_size(ctx, BPC_OUTPUT_FEATURES_NORM));
  joints = (float*)malloc(sizeof(float) * bpc_output_size(ctx, BPC_OUTPUT_JOINTS));
  EXPECT_STATUS(bpc_get_output(ctx, BPC_OUTPUT_FEATURES_NORM, feats, bpc_output_size(ctx, BPC_OUTPUT_FEATURES_NORM)),
                BPC_OK, NULL);
  EXPECT_STATUS(bpc_get_output(ctx, BPC_OUTPUT_JOINTS, joints, 10), BPC_ERR_BUFFER_TOO_SMALL, "capacity is 10");
  EXPECT_STATUS(bpc_get_output(ctx, BPC_OUTPUT_JOINTS, NULL, 10), BPC_ERR_INVALID_ARGUMENT, "out is NULL");
  EXPECT_STATUS(bpc_get_output(ctx, BPC_OUTPUT_JOINTS, joints, bpc_output_size(ctx, BPC_OUTPUT_JOINTS)), BPC_OK, NULL);
  CHECK(isfinite(joints[0]) && isfinite(feats[257 * frames - 1]));

  /* Phase, edits (strings and a struct), controlled generation. */
  nph = bpc_phase_size(model, frames);
  CHECK(nph == (size_t)frames * 10);
  A = (float*)calloc(nph, sizeof(float)); F = (float*)calloc(nph, sizeof(float));
  S = (float*)calloc(nph, sizeof(float)); B = (float*)calloc(nph, sizeof(float));
  A2 = (float*)calloc(nph, sizeof(float)); F2 = (float*)calloc(nph, sizeof(float));
  S2 = (float*)calloc(nph, sizeof(float)); B2 = (float*)calloc(nph, sizeof(float));
  ph.A = A; ph.F = F; ph.S = S; ph.B = B;
  edited.A = A2; edited.F = F2; edited.S = S2; edited.B = B2;
  EXPECT_STATUS(bpc_extract_phase(ctx, NULL, 0, 1, &ph), BPC_OK, NULL);
  CHECK(ph.n_frames == frames && ph.n_parts == 5 && ph.n_channels == 2);
  /* From given (normalised) features: the same numbers. */
  EXPECT_STATUS(bpc_extract_phase(ctx, feats, frames, 1, &edited), BPC_OK, NULL);
  CHECK(memcmp(A, A2, nph * sizeof(float)) == 0);
  edits[0] = "right_arm.A*=1.5";
  edits[1] = "legs.F*=0.5";
  edits[2] = "right_arm.S+=0.125";
  nman = (size_t)frames * info.manifold_width;
  manifold = (float*)malloc(sizeof(float) * nman);
  EXPECT_STATUS(bpc_apply_edits(model, &ph, edits, 3, NULL, 0, &edited, manifold, nman), BPC_OK, NULL);
  CHECK(fabsf(A2[1 * 2 + 0] - 1.5f * A[1 * 2 + 0]) <= 1e-5f * (1 + fabsf(A[2]))); /* right_up = part 1 */
  CHECK(A2[0] == A[0]);
  es.part = "right_arm"; es.kind = 'A'; es.channel = 0; es.value = 2.0; es.start = 0; es.end = -1; es.blend = 0;
  EXPECT_STATUS(bpc_apply_edits(model, &ph, NULL, 0, &es, 1, &edited, NULL, 0), BPC_OK, NULL);
  CHECK(fabsf(A2[2] - 2.0f * A[2]) <= 1e-5f * (1 + fabsf(A[2])) && A2[3] == A[3]);
  p.control_manifold = manifold;
  p.control_frames = frames;
  p.control_width = info.manifold_width;
  p.strength = 1.0;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_OK, NULL);
  /* The same through control_phase + edits. */
  {
    float* f1 = (float*)malloc(sizeof(float) * 257 * frames);
    float* f2 = (float*)malloc(sizeof(float) * 257 * frames);
    EXPECT_STATUS(bpc_get_output(ctx, BPC_OUTPUT_FEATURES, f1, 257 * frames), BPC_OK, NULL);
    p.control_manifold = NULL;
    p.control_phase = &ph;
    p.edits = edits;
    p.n_edits = 3;
    EXPECT_STATUS(bpc_generate(ctx, &p), BPC_OK, NULL);
    EXPECT_STATUS(bpc_get_output(ctx, BPC_OUTPUT_FEATURES, f2, 257 * frames), BPC_OK, NULL);
    CHECK(memcmp(f1, f2, sizeof(float) * 257 * frames) == 0);
    free(f1);
    free(f2);
  }
  snprintf(bvh_path, sizeof bvh_path, "%s", "test_c_api_out.bvh");
  EXPECT_STATUS(bpc_write_bvh(ctx, bvh_path), BPC_OK, NULL);
  EXPECT_STATUS(bpc_write_json(ctx, "test_c_api_out.json"), BPC_OK, NULL);
  EXPECT_STATUS(bpc_write_bvh(ctx, "/nonexistent/dir/x.bvh"), BPC_ERR_IO, "cannot open");
  EXPECT_STATUS(bpc_load_bvh_features(model, bvh_path, NULL, 0, &n_ref), BPC_OK, NULL);
  CHECK(n_ref == frames); /* a T-frame BVH reads back as T rows: control round trips keep their length */
  EXPECT_STATUS(bpc_load_bvh_features(model, "/nonexistent.bvh", NULL, 0, &n_ref), BPC_ERR_IO, "nonexistent.bvh");

  /* Kinematic edits of the last motion: same frames, the right arm's rotations (joints 9-12 of skeleton.json's
   * right_up) change, every other joint's stay exactly; a refused edit leaves the motion as it was. */
  {
    const size_t nr = (size_t)frames * 21 * 4;
    float* r1 = (float*)malloc(sizeof(float) * nr);
    float* r2 = (float*)malloc(sizeof(float) * nr);
    float* r3 = (float*)malloc(sizeof(float) * nr);
    const char* kin[1];
    bpc_context* fresh = NULL;
    size_t i;
    int arm_changed = 0, others_changed = 0;
    EXPECT_STATUS(bpc_get_output(ctx, BPC_OUTPUT_ROTATIONS, r1, nr), BPC_OK, NULL);
    kin[0] = "right_arm.A*=2";
    EXPECT_STATUS(bpc_edit_motion(ctx, kin, 1, NULL, 0), BPC_OK, NULL);
    CHECK(bpc_motion_frames(ctx) == frames);
    EXPECT_STATUS(bpc_get_output(ctx, BPC_OUTPUT_ROTATIONS, r2, nr), BPC_OK, NULL);
    for (i = 0; i < nr; ++i) {
      const int joint = (int)((i / 4) % 21);
      if (joint >= 9 && joint <= 12)
        arm_changed |= fabsf(r2[i] - r1[i]) > 1e-4f;
      else
        others_changed |= r2[i] != r1[i];
    }
    CHECK(arm_changed && !others_changed);
    kin[0] = "right_arm.A.0*=2";
    EXPECT_STATUS(bpc_edit_motion(ctx, kin, 1, NULL, 0), BPC_ERR_INVALID_ARGUMENT, "phase-channel edits");
    kin[0] = "right_arm.A*=2@0:500";
    EXPECT_STATUS(bpc_edit_motion(ctx, kin, 1, NULL, 0), BPC_ERR_INVALID_ARGUMENT, "outside the clip");
    EXPECT_STATUS(bpc_get_output(ctx, BPC_OUTPUT_ROTATIONS, r3, nr), BPC_OK, NULL);
    CHECK(memcmp(r2, r3, sizeof(float) * nr) == 0);
    EXPECT_STATUS(bpc_edit_motion(NULL, kin, 1, NULL, 0), BPC_ERR_INVALID_ARGUMENT, "ctx is NULL");
    EXPECT_STATUS(bpc_context_create(model, &fresh), BPC_OK, NULL);
    EXPECT_STATUS(bpc_edit_motion(fresh, kin, 1, NULL, 0), BPC_ERR_NO_MOTION, "no motion generated yet");
    bpc_context_free(fresh);
    free(r1);
    free(r2);
    free(r3);
  }

  /* Bad inputs. */
  p = bpc_generate_default_params();
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "neither text nor text_embedding");
  p.text = "a person walks";
  p.n_frames = 0;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "n_frames 0 is outside [1, 64]");
  p.n_frames = 65;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "n_frames 65 is outside [1, 64]");
  p.n_frames = 8;
  p.sampler = (bpc_sampler)7;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "unknown sampler 7");
  p.sampler = BPC_SAMPLER_LCM;
  p.guidance = NAN;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "guidance is NaN");
  p.guidance = -1;
  /* The flow sampler's guidance settings reach the pipeline: < 0 = the model's default, refused for LCM and
   * NaN; late guidance off (t 0) is the plain sampler bit for bit, on it changes the motion; autoguidance needs
   * a guide backbone (the test model has none). */
  CHECK(p.late_guidance < 0 && p.late_guidance_t < 0 && p.autoguidance < 0);
  p.autoguidance = 0;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "autoguidance is a flow sampler setting (sampler lcm)");
  p.autoguidance = -1;
  p.late_guidance = 4;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "late guidance is a flow sampler setting");
  p.late_guidance = NAN;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "late_guidance is NaN");
  p.late_guidance = -1;
  p.sampler = BPC_SAMPLER_FLOW;
  p.steps = 4;
  p.autoguidance = 2;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT,
                "autoguidance 2: the model has no guide backbone (component denoiser_flow_guide)");
  p.autoguidance = NAN;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "autoguidance is NaN");
  p.autoguidance = 0; /* CFG, as the default */
  {
    const size_t n = (size_t)8 * 257;
    float* plain = (float*)malloc(sizeof(float) * n);
    float* late = (float*)malloc(sizeof(float) * n);
    float diff = 0;
    size_t i;
    EXPECT_STATUS(bpc_generate(ctx, &p), BPC_OK, NULL);
    EXPECT_STATUS(bpc_get_output(ctx, BPC_OUTPUT_FEATURES_NORM, plain, n), BPC_OK, NULL);
    p.late_guidance = 6;
    p.late_guidance_t = 0; /* off */
    EXPECT_STATUS(bpc_generate(ctx, &p), BPC_OK, NULL);
    EXPECT_STATUS(bpc_get_output(ctx, BPC_OUTPUT_FEATURES_NORM, late, n), BPC_OK, NULL);
    CHECK(memcmp(plain, late, sizeof(float) * n) == 0);
    p.late_guidance_t = 0.6;
    EXPECT_STATUS(bpc_generate(ctx, &p), BPC_OK, NULL);
    EXPECT_STATUS(bpc_get_output(ctx, BPC_OUTPUT_FEATURES_NORM, late, n), BPC_OK, NULL);
    for (i = 0; i < n; ++i) diff = fmaxf(diff, fabsf(late[i] - plain[i]));
    CHECK(diff > 1e-4f);
    p.late_guidance_t = 1.5;
    EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "must be in [0, 1], got 1.5");
    free(plain);
    free(late);
  }
  p = bpc_generate_default_params();
  p.text = "a person walks";
  p.n_frames = 8;
  emb = (float*)calloc((size_t)info.text_dim, sizeof(float));
  EXPECT_STATUS(bpc_embed(ctx, "a person walks", emb, (size_t)info.text_dim), BPC_OK, NULL);
  EXPECT_STATUS(bpc_embed(ctx, "a person walks", emb, 2), BPC_ERR_BUFFER_TOO_SMALL, NULL);
  p.text = NULL;
  p.text_embedding = emb;
  p.text_embedding_size = info.text_dim;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_OK, NULL);
  emb[1] = NAN;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "text embedding contains NaN");
  p.text_embedding_size = 3;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "text_embedding_size is 3");
  p.text_embedding = NULL;
  p.text = "";
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "no text and no text embedding");
  p.text = " !! ";
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "has no words");
  p.text = "a person walks";
  p.initial_noise = emb; /* only the size is looked at: wrong */
  p.initial_noise_size = 3;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "the latent of 8 frames has 32 values");
  p.initial_noise = NULL;
  p.initial_noise_size = 0;
  p.sampler = BPC_SAMPLER_DDIM;
  p.control_manifold = manifold;
  p.control_frames = 8;
  p.control_width = info.manifold_width;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_UNSUPPORTED, "no Phase ControlNet for the ddim sampler");
  p.sampler = BPC_SAMPLER_LCM;
  p.control_frames = 9;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "control phase has 9 frames, generating 8");
  p.control_manifold = NULL;
  p.n_edits = 1;
  p.edits = edits;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "edits given without a control_phase");
  edits[0] = "tail.A*=2";
  EXPECT_STATUS(bpc_apply_edits(model, &ph, edits, 1, NULL, 0, NULL, manifold, nman), BPC_ERR_INVALID_ARGUMENT,
                "unknown body part 'tail'");
  edits[0] = "right_arm.A+=2";
  EXPECT_STATUS(bpc_apply_edits(model, &ph, edits, 1, NULL, 0, NULL, manifold, nman), BPC_ERR_INVALID_ARGUMENT,
                "A and F are scaled");
  edits[0] = "right_arm.B+=0.5";
  EXPECT_STATUS(bpc_apply_edits(model, &ph, edits, 1, NULL, 0, NULL, manifold, nman), BPC_ERR_INVALID_ARGUMENT,
                "does not carry B");
  edits[0] = "right_arm.A*=";
  EXPECT_STATUS(bpc_apply_edits(model, &ph, edits, 1, NULL, 0, NULL, manifold, nman), BPC_ERR_INVALID_ARGUMENT,
                "cannot parse edit");
  edits[0] = NULL;
  EXPECT_STATUS(bpc_apply_edits(model, &ph, edits, 1, NULL, 0, NULL, manifold, nman), BPC_ERR_INVALID_ARGUMENT,
                "edit string 0 is NULL");
  edits[0] = "right_arm.A*=2";
  EXPECT_STATUS(bpc_apply_edits(model, &ph, edits, 1, NULL, 0, NULL, manifold, 3), BPC_ERR_BUFFER_TOO_SMALL, NULL);
  es.part = "tail";
  EXPECT_STATUS(bpc_apply_edits(model, &ph, NULL, 0, &es, 1, NULL, manifold, nman), BPC_ERR_INVALID_ARGUMENT,
                "unknown body part 'tail'");
  es.part = NULL;
  EXPECT_STATUS(bpc_apply_edits(model, &ph, NULL, 0, &es, 1, NULL, manifold, nman), BPC_ERR_INVALID_ARGUMENT,
                "part is NULL");
  EXPECT_STATUS(bpc_apply_edits(model, NULL, NULL, 0, NULL, 0, NULL, manifold, nman), BPC_ERR_INVALID_ARGUMENT,
                "params is NULL");
  ph.A = NULL;
  EXPECT_STATUS(bpc_extract_phase(ctx, NULL, 0, 1, &ph), BPC_ERR_INVALID_ARGUMENT, "is NULL");
  ph.A = A;
  feats[5] = NAN;
  EXPECT_STATUS(bpc_extract_phase(ctx, feats, frames, 1, &ph), BPC_ERR_INVALID_ARGUMENT, "NaN");
  EXPECT_STATUS(bpc_extract_phase(ctx, feats, frames, 0, &ph), BPC_ERR_INVALID_ARGUMENT, "NaN");
  EXPECT_STATUS(bpc_extract_phase(ctx, feats, 0, 1, &ph), BPC_ERR_INVALID_ARGUMENT, "n_frames must be >= 1");
  CHECK(strlen(bpc_last_error()) > 0);

  /* Issue #12: absurd control sizes are refused before any buffer is resized (they used to resize the context's
   * control buffer first: BPC_ERR_OUT_OF_MEMORY, then a double free in the next call or bpc_context_free). */
  p = bpc_generate_default_params();
  p.text = "a person walks";
  p.n_frames = 8;
  p.control_manifold = manifold;
  p.control_frames = 1 << 30;
  p.control_width = 1 << 30;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "control phase has 1073741824 frames");
  p.control_frames = 8;
  p.control_width = -5;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "control phase has -5 columns");
  p.control_manifold = NULL;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_OK, NULL); /* the context is still sound */
  CHECK(bpc_motion_frames(ctx) == 8);

  /* A failed generate leaves the context as it was: the last motion, its joints and features unchanged. */
  {
    const size_t nf = bpc_output_size(ctx, BPC_OUTPUT_FEATURES), nj = bpc_output_size(ctx, BPC_OUTPUT_JOINTS);
    float* before = (float*)malloc(sizeof(float) * nf);
    float* after = (float*)malloc(sizeof(float) * nf);
    EXPECT_STATUS(bpc_get_output(ctx, BPC_OUTPUT_FEATURES, before, nf), BPC_OK, NULL);
    p.sampler = BPC_SAMPLER_DDIM;
    p.steps = 3;
    p.guidance = 3e38; /* finite, within float range, and far too large: the motion is not finite */
    EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "not finite");
    CHECK(bpc_motion_frames(ctx) == 8);
    CHECK(bpc_output_size(ctx, BPC_OUTPUT_JOINTS) == nj);
    EXPECT_STATUS(bpc_get_output(ctx, BPC_OUTPUT_FEATURES, after, nf), BPC_OK, NULL);
    CHECK(memcmp(before, after, sizeof(float) * nf) == 0);
    EXPECT_STATUS(bpc_get_output(ctx, BPC_OUTPUT_JOINTS, joints, nj), BPC_OK, NULL);
    p.guidance = 1e300; /* beyond float */
    EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "within float range");
    p.sampler = BPC_SAMPLER_LCM;
    p.steps = 0;
    p.guidance = -1;
    free(before);
    free(after);
  }

  /* Enum values outside their enumerators are errors, read without loading them as the enum type. */
  CHECK(bpc_output_size(ctx, (bpc_output)99) == 0);
  EXPECT_STATUS(bpc_get_output(ctx, (bpc_output)99, feats, 1000), BPC_ERR_INVALID_ARGUMENT, "unknown output 99");
  EXPECT_STATUS(bpc_get_output(ctx, (bpc_output)-1, feats, 1000), BPC_ERR_INVALID_ARGUMENT, "unknown output -1");
  CHECK(strcmp(bpc_status_name((bpc_status)42), "BPC_ERR_UNKNOWN") == 0);
  p.sampler = (bpc_sampler)-3;
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "unknown sampler -3");
  p.sampler = BPC_SAMPLER_LCM;

  /* Text must be valid UTF-8. */
  p.text = "a person \xff walks";
  EXPECT_STATUS(bpc_generate(ctx, &p), BPC_ERR_INVALID_ARGUMENT, "invalid UTF-8 at byte offset 9");
  EXPECT_STATUS(bpc_embed(ctx, "caf\xc3", emb, (size_t)info.text_dim), BPC_ERR_INVALID_ARGUMENT, "invalid UTF-8");
  EXPECT_STATUS(bpc_embed(ctx, "a person walks \xc3\xa9", emb, (size_t)info.text_dim), BPC_OK, NULL);
  p.text = "a person walks";

  /* Edits: absurd, negative and non-finite scales and shifts, and blends beyond any clip, are refused. */
  {
    static const char* const bad[][2] = {{"right_arm.A*=1e308", "scale must be in [0, 1000]"},
                                         {"right_arm.S+=1e300", "shift must be in [-1000, 1000]"},
                                         {"right_arm.A*=2@1:5:2147483647", "blend 2147483647 is more than 1000000"}};
    size_t i;
    for (i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
      edits[0] = bad[i][0];
      EXPECT_STATUS(bpc_apply_edits(model, &ph, edits, 1, NULL, 0, NULL, manifold, nman), BPC_ERR_INVALID_ARGUMENT,
                    bad[i][1]);
    }
  }
  edits[0] = "right_arm.A*=2@1:5:1000000"; /* a ramp longer than the clip: fine, and quick */
  EXPECT_STATUS(bpc_apply_edits(model, &ph, edits, 1, NULL, 0, NULL, manifold, nman), BPC_OK, NULL);
  es.part = "right_arm"; es.kind = 'A'; es.channel = -1; es.value = -2.0; es.start = 0; es.end = -1; es.blend = 0;
  EXPECT_STATUS(bpc_apply_edits(model, &ph, NULL, 0, &es, 1, NULL, manifold, nman), BPC_ERR_INVALID_ARGUMENT,
                "scale must be in [0, 1000], got -2");
  es.value = 2.0; es.start = 1; es.end = 5; es.blend = 2147483647; /* the struct path reaches the same check */
  EXPECT_STATUS(bpc_apply_edits(model, &ph, NULL, 0, &es, 1, NULL, manifold, nman), BPC_ERR_INVALID_ARGUMENT,
                "blend must be at most 1000000");

  /* A context stays usable after its model is freed (it shares the model's data). */
  {
    bpc_model* m2 = NULL;
    bpc_context* c2 = NULL;
    EXPECT_STATUS(bpc_model_load(BPC_DATA_DIR "/test_model", &m2), BPC_OK, NULL);
    EXPECT_STATUS(bpc_context_create(m2, &c2), BPC_OK, NULL);
    bpc_model_free(m2);
    EXPECT_STATUS(bpc_generate(c2, &p), BPC_OK, NULL);
    CHECK(bpc_output_size(c2, BPC_OUTPUT_JOINTS) == (size_t)8 * 21 * 3);
    EXPECT_STATUS(bpc_get_output(c2, BPC_OUTPUT_JOINTS, joints, bpc_output_size(c2, BPC_OUTPUT_JOINTS)), BPC_OK, NULL);
    EXPECT_STATUS(bpc_write_json(c2, "test_c_api_freed_model.json"), BPC_OK, NULL);
    bpc_context_free(c2);
    remove("test_c_api_freed_model.json");
  }

  free(feats); free(joints); free(emb); free(manifold);
  free(A); free(F); free(S); free(B); free(A2); free(F2); free(S2); free(B2);
  bpc_context_free(ctx);
  bpc_model_free(model);
  remove("test_c_api_out.bvh");
  remove("test_c_api_out.json");
  if (g_failures) {
    fprintf(stderr, "%d check(s) failed\n", g_failures);
    return 1;
  }
  printf("all C API checks passed\n");
  return 0;
}
