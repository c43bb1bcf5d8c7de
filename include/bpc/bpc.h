/* bpc/bpc.h - the C API of bpc: text-to-motion generation with body-part phase control (docs/api.md).
 *
 * A thin, stable wrapper over the C++ API (bpc/pipeline.hpp). C89 to C11 (and C++); include it from C or C++.
 *
 * LINKING
 *   Every function is BPC_API: exported from the shared library (libbpc.so, built with hidden visibility, so
 *   the C API is all it exports), a plain declaration for the static libbpc.a (C++ inside: link with the C++
 *   runtime, OpenMP and zlib; pkg-config --libs bpc / CMake bpc::bpc do that). Define BPC_SHARED when using
 *   a shared bpc on Windows (CMake's bpc::bpc and bpc.pc define it for a shared bpc).
 *
 * OWNERSHIP
 *   - bpc_model_load() returns a model the caller frees with bpc_model_free(); bpc_context_create() returns a
 *     context freed with bpc_context_free(). A context shares the model's data: the model and its contexts
 *     may be freed in any order (a context stays usable after bpc_model_free of its model).
 *   - Every output goes to a buffer the CALLER owns: query its size first (bpc_output_size, bpc_phase_size,
 *     bpc_model_get_info), pass the buffer and its capacity in floats; a too small buffer is an error
 *     (BPC_ERR_BUFFER_TOO_SMALL), never an overflow.
 *   - Input pointers are only read during the call; the library keeps no pointer to caller memory.
 *   - Strings returned by the library (bpc_version, bpc_last_error, bpc_model_info.name) are owned by it.
 *
 * THREADING
 *   - A bpc_model is immutable once loaded: any number of threads may use one model at the same time.
 *   - A bpc_context holds per-thread scratch buffers and the last generated motion: use one context per
 *     thread (a context must not be used by two threads at once). Generation allocates nothing after the
 *     first call with the same sizes (apart from the kinematics and Eigen's multi-threaded GEMM).
 *   - bpc_last_error() is thread-local: it describes the last failed call made by the calling thread.
 *
 * ERRORS
 *   Every function returning bpc_status catches all C++ exceptions. BPC_OK (0) is success; on failure the
 *   message is in bpc_last_error(). NULL arguments are errors (BPC_ERR_INVALID_ARGUMENT), never crashes; so are
 *   enum values outside their enumerators and text that is not valid UTF-8. A failed call leaves its context as
 *   it was (the last motion, if any, is still the last successful one). docs/api.md "Guarantees".
 *
 * LAYOUTS (row-major float32)
 *   features [T, D]; joint positions [T, J, 3] (metres, global); rotations [T, J, 4] unit quaternions w x y z
 *   (local, joint 0 global); phase parameters A, F, S, B each [T, parts * K] (column part * K + k, parts in the
 *   order left_up, right_up, left_low, right_low, trunk); phase manifold [T, manifold_width].
 */
#ifndef BPC_BPC_H
#define BPC_BPC_H

#include <stddef.h>
#include <stdint.h>

/* BPC_API: the visibility / linkage of the C API (see LINKING). */
#ifndef BPC_API
#if defined(_WIN32) || defined(__CYGWIN__)
#if defined(BPC_SHARED) && defined(BPC_BUILDING_LIBRARY)
#define BPC_API __declspec(dllexport)
#elif defined(BPC_SHARED)
#define BPC_API __declspec(dllimport)
#else
#define BPC_API
#endif
#elif defined(__GNUC__) && __GNUC__ >= 4
#define BPC_API __attribute__((visibility("default")))
#else
#define BPC_API
#endif
#endif

#ifdef __cplusplus
extern "C" {
#endif

#define BPC_VERSION_MAJOR 0
#define BPC_VERSION_MINOR 1
#define BPC_VERSION_PATCH 0

/* ---- status ------------------------------------------------------------------------------------------- */
typedef enum bpc_status {
  BPC_OK = 0,
  BPC_ERR_INVALID_ARGUMENT = 1, /* NULL pointer, out-of-range or non-finite value, bad edit, unknown part */
  BPC_ERR_MODEL = 2,            /* model directory: missing file, checksum, format version, inconsistent sizes */
  BPC_ERR_IO = 3,               /* reading an input file (BVH) or writing an output file */
  BPC_ERR_UNSUPPORTED = 4,      /* the model lacks what was asked (sampler, ControlNet, phase extractor) */
  BPC_ERR_BUFFER_TOO_SMALL = 5, /* an output buffer's capacity is below the size query's answer */
  BPC_ERR_NO_MOTION = 6,        /* the context has not generated a motion yet */
  BPC_ERR_OUT_OF_MEMORY = 7,
  BPC_ERR_INTERNAL = 8,         /* any other failure (a bug: please report it with bpc_last_error()) */
  BPC_ERR_CANCELLED = 9         /* the progress callback stopped the generation (bpc_context_set_progress) */
} bpc_status;

/* "0.1.0" */
BPC_API const char* bpc_version(void);
/* Message of the last failed call on this thread ("" when none). Valid until the next failing call. */
BPC_API const char* bpc_last_error(void);
/* Short name of a status ("BPC_OK", "BPC_ERR_INVALID_ARGUMENT", ...). */
BPC_API const char* bpc_status_name(bpc_status s);

/* ---- model and context -------------------------------------------------------------------------------- */
typedef struct bpc_model bpc_model;
typedef struct bpc_context bpc_context;

/* Loads an exported model directory (model.json + one .npz per component, motion_stats.npz, skeleton.json),
 * verifying the format version and every file's SHA-256. *out is set to NULL on failure. */
BPC_API bpc_status bpc_model_load(const char* dir, bpc_model** out);
BPC_API void bpc_model_free(bpc_model* model); /* NULL is a no-op */

typedef struct bpc_model_info {
  const char* name;        /* model.json "name" (owned by the model) */
  int format_version;
  int max_frames;          /* generation length limit (frames) */
  int n_features;          /* D */
  int n_joints;            /* J */
  int text_dim;            /* text embedding size */
  int max_words;
  int n_latent, latent_dim; /* latent tokens at max_frames (the most), token width; initial noise of
                               n_frames is [bpc_noise_size(model, n_frames)] floats */
  double fps;
  int has_lcm, has_ddim, has_flow;            /* samplers present (1 / 0) */
  int has_control_lcm, has_control_flow;      /* Phase ControlNets present */
  int has_phase_extractor;
  int phase_parts, phase_channels;            /* P, K */
  int phase_with_offset;                      /* the manifold carries B (B edits allowed) */
  int manifold_width;                         /* 2 P K (+ P K) */
  int n_components;
  int frames_per_token;       /* > 0: time-invariant latent, ceil(n_frames / frames_per_token) tokens; 0: n_latent */
  int max_frames_windowed;    /* the n_frames limit of bpc_generate: 20000 with frames_per_token > 0 (beyond
                                 max_frames, generated window by window), else max_frames */
} bpc_model_info;
BPC_API bpc_status bpc_model_get_info(const bpc_model* model, bpc_model_info* info);

/* One context per thread; preallocates its scratch on first use. */
BPC_API bpc_status bpc_context_create(const bpc_model* model, bpc_context** out);
BPC_API void bpc_context_free(bpc_context* ctx); /* NULL is a no-op */

/* ---- phase parameters and edits ----------------------------------------------------------------------- */
/* Phase parameters of one clip in caller-owned buffers; each of A, F, S, B holds n_frames * n_parts *
 * n_channels floats (bpc_phase_size). As an output, n_frames / n_parts / n_channels are filled in. */
typedef struct bpc_phase {
  int n_frames, n_parts, n_channels;
  float* A; /* amplitude */
  float* F; /* frequency (Hz) */
  float* S; /* phase shift (cycles) */
  float* B; /* offset */
} bpc_phase;

/* Floats of the initial noise z_T (and of each LCM re-noising) for a clip of n_frames frames: latent tokens of
 * n_frames (n_latent, or ceil(n_frames / frames_per_token)) * latent_dim (0 on error). */
BPC_API size_t bpc_noise_size(const bpc_model* model, int n_frames);

/* Floats per parameter (A, F, S or B) of a clip of n_frames frames: n_frames * parts * channels (0 on error). */
BPC_API size_t bpc_phase_size(const bpc_model* model, int n_frames);

/* One edit as a struct (the same as an edit string "part.K[.channel](*=|+=)value[@start:end[:blend]]"). */
typedef struct bpc_edit {
  const char* part; /* part, alias or group: left_up right_up left_low right_low trunk, left_arm right_arm
                       left_leg right_leg, arms legs all */
  char kind;        /* 'A' (scale), 'F' (scale, phase re-integrated), 'S' (shift, cycles), 'B' (shift) */
  int channel;      /* phase channel, -1 = all */
  double value;     /* scale for A / F, shift for S / B */
  int start, end;   /* frame range [start, end); end = -1: the whole clip (start ignored) */
  int blend;        /* linear ramp frames outside each edge */
} bpc_edit;

/* Applies edits in order to `params`: edit strings (`edits`, n_edits of them, may be NULL when n_edits == 0)
 * first, then edit structs (`edit_structs`, n_structs). Writes the edited parameters to `out_params`
 * (nullable; its buffers as for bpc_extract_phase) and the phase manifold to `manifold` (nullable;
 * n_frames * manifold_width floats, capacity `manifold_capacity`). */
BPC_API bpc_status bpc_apply_edits(const bpc_model* model, const bpc_phase* params, const char* const* edits,
                                   int n_edits, const bpc_edit* edit_structs, int n_structs, bpc_phase* out_params,
                                   float* manifold, size_t manifold_capacity);

/* The phase manifold of `params` (no edits): n_frames * manifold_width floats. */
BPC_API bpc_status bpc_phase_manifold(const bpc_model* model, const bpc_phase* params, float* manifold, size_t capacity);

/* ---- generation --------------------------------------------------------------------------------------- */
typedef enum bpc_sampler { BPC_SAMPLER_LCM = 0, BPC_SAMPLER_DDIM = 1, BPC_SAMPLER_FLOW = 2 } bpc_sampler;

/* One entry of a text timeline (bpc_generate_params.timeline): from start_frame on (until the next entry's
 * start) the motion follows `text` (UTF-8). */
typedef struct bpc_timeline_segment {
  int start_frame;
  const char* text;
} bpc_timeline_segment;

typedef struct bpc_generate_params {
  const char* text;              /* UTF-8 prompt; used when text_embedding is NULL */
  const float* text_embedding;   /* [text_dim] or NULL */
  int text_embedding_size;       /* number of floats in text_embedding */
  int n_frames;                  /* 1 .. info.max_frames_windowed (default 120); beyond max_frames (one window)
                                    the motion is generated window by window (docs/long_motion.md) */
  uint64_t seed;                 /* noise seed (default 0) */
  bpc_sampler sampler;           /* default LCM */
  int steps;                     /* 0 = model default (LCM: 1, 2 or 4) */
  double guidance;               /* < 0 = model default; LCM: embedded w, DDIM / flow: CFG scale */
  /* Control (optional). Either a manifold [control_frames, control_width] ... */
  const float* control_manifold;
  int control_frames, control_width;
  /* ... or phase parameters (e.g. from bpc_extract_phase), turned into the manifold after `edits` (edit
   * strings, n_edits) are applied to them. control_manifold wins when both are given. */
  const bpc_phase* control_phase;
  const char* const* edits;
  int n_edits;
  double strength;               /* < 0 = model default (control_strength, 1.0) */
  const float* initial_noise;    /* [bpc_noise_size(model, n_frames)] z_T or NULL (= from the seed); single
                                    window only */
  int initial_noise_size;
  /* A text timeline instead of text / text_embedding (both NULL then): n_timeline entries, the first at frame
   * 0, starts increasing and below n_frames, each segment at least one transition long; starts are rounded to
   * the model's latent token (frames_per_token frames). Generated window by window, the text switched at each
   * start with a transition of transition_frames frames centred on it. NULL = none (n_timeline 0). */
  const bpc_timeline_segment* timeline;
  int n_timeline;
  int overlap_frames;    /* windowed generation: frames shared by consecutive windows (0 = default, 32 frames
                            as whole latent tokens; rounded to whole tokens, at most half a window); each window's shared tokens
                            are inpainted from the previous one and the features cross-faded over them */
  int transition_frames; /* a timeline's transition length (0 = default, 32 frames; an even number of tokens) */
  /* A motion to continue (NULL = none): unnormalised features [prefix_frames, n_features] (e.g. from
   * bpc_load_bvh_features), at least frames_per_token frames and fewer than n_frames, which counts them. The
   * result starts with this motion (its last overlap frames cross-faded into the continuation) and goes on
   * with `text` (or a timeline: segment 0 continues it, the timeline's frames count it, segment 1's transition
   * must begin after it); its last latent tokens condition the first generated window. */
  const float* prefix_features;
  int prefix_frames;
  /* Flow sampler only (docs/pipeline.md "Late guidance", "Autoguidance"); < 0 = the model's default. Another
   * sampler with any of them >= 0 is an error (BPC_ERR_INVALID_ARGUMENT), as is NaN. */
  double late_guidance;    /* the CFG scale of the low-noise steps, flow time t <= late_guidance_t */
  double late_guidance_t;  /* where late guidance starts, 0 .. 1 (0 = off) */
  double autoguidance;     /* w: guide the flow backbone with the model's weaker guide backbone instead of CFG
                              (needs the denoiser_flow_guide component; 0 = CFG; exclusive with guidance and
                              late guidance while > 0) */
} bpc_generate_params;

/* Defaults: no text, 120 frames, seed 0, LCM, model-default steps / guidance / strength / late guidance /
 * autoguidance, no control, no timeline, default overlap and transition. Start from these: a zeroed struct asks
 * for guidance 0 and autoguidance 0. */
BPC_API bpc_generate_params bpc_generate_default_params(void);

/* Generates a motion into the context (replacing its last motion). */
BPC_API bpc_status bpc_generate(bpc_context* ctx, const bpc_generate_params* params);

/* Kinematic edits of the context's last motion (bpc::edit_motion, docs/pipeline.md "Edit modes"): each edit
 * (strings first, then structs, in order; A, F and S on whole parts, no channel) changes the named parts' joint
 * rotations in the motion itself (A: scaled about their mean, F: retimed, S: shifted by cycles of the part's
 * dominant frequency); every other joint keeps its rotation and the motion its frame count. The last motion is
 * replaced only when every edit succeeds. BPC_ERR_NO_MOTION before a generation; an edit that cannot apply
 * (channel or B edit, frame range outside the motion, a part that does not oscillate for S, ...):
 * BPC_ERR_INVALID_ARGUMENT with the reason in bpc_last_error(). */
BPC_API bpc_status bpc_edit_motion(bpc_context* ctx, const char* const* edits, int n_edits, const bpc_edit* edit_structs,
                                   int n_structs);

/* Text embedding of `text` into out[text_dim]. */
BPC_API bpc_status bpc_embed(bpc_context* ctx, const char* text, float* out, size_t capacity);

/* ---- outputs of the last motion ----------------------------------------------------------------------- */
typedef enum bpc_output {
  BPC_OUTPUT_FEATURES = 0,      /* [T, D] unnormalised features */
  BPC_OUTPUT_FEATURES_NORM = 1, /* [T, D] normalised features */
  BPC_OUTPUT_JOINTS = 2,        /* [T, J, 3] joint positions */
  BPC_OUTPUT_ROTATIONS = 3      /* [T, J, 4] local rotations, quaternions w x y z */
} bpc_output;

BPC_API int bpc_motion_frames(const bpc_context* ctx);                     /* T of the last motion, 0 when none */
BPC_API size_t bpc_output_size(const bpc_context* ctx, bpc_output which);  /* floats; 0 when no motion */
BPC_API bpc_status bpc_get_output(const bpc_context* ctx, bpc_output which, float* out, size_t capacity);

/* Writes the last motion as BVH (centimetres) / bpc-motion JSON. */
BPC_API bpc_status bpc_write_bvh(const bpc_context* ctx, const char* path);
BPC_API bpc_status bpc_write_json(const bpc_context* ctx, const char* path);
/* Writes the last motion as glTF 2.0: `path` ending in .gltf (JSON, buffer embedded) or .glb (binary); any
 * other ending is BPC_ERR_INVALID_ARGUMENT. One node per joint (bpc_model_joint_name), a skin with inverse bind
 * matrices, a small skinned stick-figure mesh, one animation (root translation + every joint's rotation, one
 * keyframe per frame at the model's fps), metres, +Y up, facing +Z. */
BPC_API bpc_status bpc_write_gltf(const bpc_context* ctx, const char* path);
/* Writes the last motion as BVH with lengths in metres (units_metres != 0) or centimetres (0, as
 * bpc_write_bvh; what bpc_load_bvh_features reads). */
BPC_API bpc_status bpc_write_bvh_units(const bpc_context* ctx, const char* path, int units_metres);

/* Phase parameters of features [n_frames, D] (normalised when `normalised` != 0, else normalised with the
 * model's statistics first), or of the context's last motion when features is NULL (n_frames ignored).
 * out->A..B must each hold bpc_phase_size(model, T) floats. */
BPC_API bpc_status bpc_extract_phase(bpc_context* ctx, const float* features, int n_frames, int normalised, bpc_phase* out);

/* A reference motion from a BVH file: unnormalised features [T, D] at the model's fps (T = BVH frames at the
 * model's fps - 1). With out == NULL only *n_frames is set (size query). */
BPC_API bpc_status bpc_load_bvh_features(const bpc_model* model, const char* path, float* out, size_t capacity, int* n_frames);

/* ---- engine hooks ------------------------------------------------------------------------------------- */
/* Skeleton of the model: joint j's name ("Hips", ...; owned by the model), NULL when j is outside
 * [0, n_joints). Joint 0 is the root; parents come before their children. */
BPC_API const char* bpc_model_joint_name(const bpc_model* model, int joint);
/* Parents (parents[j] = parent joint index, -1 for the root; n_joints ints) and rest offsets (offsets[3 j + c],
 * metres, from the parent in the T-pose rest frames that the rotations of BPC_OUTPUT_ROTATIONS are relative to;
 * joint 0's offset is its rest position). Either buffer may be NULL (not written); a capacity (in ints /
 * floats) below n_joints / 3 n_joints is BPC_ERR_BUFFER_TOO_SMALL. */
BPC_API bpc_status bpc_model_get_skeleton(const bpc_model* model, int* parents, size_t parents_capacity, float* offsets,
                                          size_t offsets_capacity);

/* The words of `text` outside the model's vocabulary and its word map (generated as <unk>), in text order, separated by single
 * spaces, NUL-terminated, into out[capacity] (out may be NULL: only the sizes). *n_words (nullable) receives
 * their number, *size (nullable) the bytes the list needs including the NUL. A too small buffer is
 * BPC_ERR_BUFFER_TOO_SMALL (with *size set). A text without words or with too many words is
 * BPC_ERR_INVALID_ARGUMENT, as for bpc_generate. bpc_generate also reports unknown words through the log
 * callback (BPC_LOG_WARNING). */
BPC_API bpc_status bpc_text_unknown_words(const bpc_model* model, const char* text, char* out, size_t capacity,
                                          int* n_words, size_t* size);

/* How the model reads `text`: the model's word map (word_map.json in the model directory: WordNet synonyms,
 * hypernyms and inflections of vocabulary words; docs/vocabulary.md) replaces each word outside the vocabulary
 * by a vocabulary word, and a word neither known nor mapped reads as "<unk>". Writes the words as the model
 * reads them, separated by single spaces, NUL-terminated ("a person jogs" for "A person jogging!") into
 * out[capacity] (out may be NULL: only the counts and size). *n_mapped (nullable): the mapped words;
 * *n_known (nullable): the words known or mapped - 0 means bpc_generate and bpc_embed refuse the text
 * (BPC_ERR_INVALID_ARGUMENT, "no word is known to the model"); *size (nullable): the bytes needed including
 * the NUL. Errors as for bpc_text_unknown_words. bpc_generate logs each mapping (BPC_LOG_INFO, "mapped jogging
 * -> jogs"). */
BPC_API bpc_status bpc_text_read(const bpc_model* model, const char* text, char* out, size_t capacity, int* n_mapped,
                                 int* n_known, size_t* size);

/* The word-map replacements of `text`, in text order, as "written->read" pairs separated by single spaces
 * ("jogging->jogs strolls->walks"; "" when none), NUL-terminated, into out[capacity] (out may be NULL).
 * *n (nullable) receives their number, *size (nullable) the bytes needed including the NUL. Errors as for
 * bpc_text_unknown_words. */
BPC_API bpc_status bpc_text_mappings(const bpc_model* model, const char* text, char* out, size_t capacity, int* n,
                                     size_t* size);

/* The parts of `text` joined by the word "then", as a timeline's texts (what `bpc generate --text` does with such
 * a text): "a person walks forward and then waves" -> "a person walks forward", "waves". Each part is its words
 * (lower-case a-z) joined by single spaces; an "and" right before "then" and empty parts are dropped; a text
 * without "then" is one part. The parts are written one after another into out[capacity] (out may be NULL),
 * each NUL-terminated ("a person walks forward\0waves\0"); *n_parts (nullable) receives their number (0 for a
 * text without words), *size (nullable) the bytes needed. To generate them, give each part a
 * bpc_timeline_segment (the CLI starts part i at frame i * n_frames / n_parts). */
BPC_API bpc_status bpc_split_then(const char* text, char* out, size_t capacity, int* n_parts, size_t* size);

/* OpenMP threads of the calls made with this context (bpc_generate, bpc_embed, bpc_extract_phase): 0 = the
 * OpenMP default ($OMP_NUM_THREADS, else every core), n >= 1 = n threads. Applies to the calling thread
 * during each call only, so contexts on different threads may use different counts. */
BPC_API bpc_status bpc_context_set_threads(bpc_context* ctx, int n_threads);

/* Progress / cancel callback of bpc_generate: called on the generating thread before each sampler step with
 * (step, total) = (0, steps) ... (steps - 1, steps) and once with (steps, steps) before decoding. Return 0
 * to go on, non-zero to stop: bpc_generate then returns BPC_ERR_CANCELLED and the context keeps its previous
 * motion. fn NULL removes the callback. `user` is passed back unchanged. */
typedef int (*bpc_progress_fn)(int step, int total, void* user);
BPC_API bpc_status bpc_context_set_progress(bpc_context* ctx, bpc_progress_fn fn, void* user);

/* Log messages of the library: every failed call (BPC_LOG_ERROR, the bpc_last_error() text), warnings
 * (unknown words of a prompt), information (a model loaded). One callback for the process; it may be called
 * from any thread that calls into bpc, at the same time from several (make it thread-safe). fn NULL: no
 * logging (the default). Set it before starting threads that use bpc. */
typedef enum bpc_log_level { BPC_LOG_ERROR = 0, BPC_LOG_WARNING = 1, BPC_LOG_INFO = 2 } bpc_log_level;
typedef void (*bpc_log_fn)(bpc_log_level level, const char* message, void* user);
BPC_API void bpc_set_log_callback(bpc_log_fn fn, void* user);

/* Allocator hook: the heap blocks of bpc's matrices - model weights, context workspaces and scratch, generated
 * motions, phase parameters, every block bpc's own code takes with malloc / calloc / realloc / free (Eigen
 * storage) - come from alloc(size, user) and go back through free_fn(ptr, user) (realloc = alloc + copy + free).
 * Not routed: small bookkeeping made with C++ operator new (strings, vectors, maps, parsed JSON, the transient
 * .npz read buffers while loading) and the allocations inside the C++ runtime, OpenMP and zlib.
 *   - alloc must return memory aligned like malloc's (16 bytes) or NULL (the call in progress then fails with
 *     BPC_ERR_OUT_OF_MEMORY and leaves things as they were, see docs/api.md "Guarantees"); bpc asks for 16
 *     bytes more than each block (a header that records the allocator of the block).
 *   - Each block is freed by the allocator it came from, so the hook may be set or changed at any time; the
 *     functions and `user` must stay usable until every block taken through them is freed: until every model
 *     and context created or used while they were set is freed. Usually: call it once, before bpc_model_load.
 *   - Process-wide. The switch itself is atomic (any thread may call it), but alloc / free_fn are called from
 *     every thread that calls into bpc and from OpenMP worker threads, at the same time: they must be
 *     thread-safe.
 *   - alloc and free_fn both NULL: back to malloc / free (the default). Exactly one NULL:
 *     BPC_ERR_INVALID_ARGUMENT.
 *   - Supported by the shared libbpc.so on GNU/Linux (its calls to malloc, calloc, realloc and free are bound to
 *     the hook at link time). With the static libbpc.a, bpc's code is part of the program and its allocations are
 *     the program's own (replace malloc to route them): bpc_set_allocator returns BPC_ERR_UNSUPPORTED (BPC_OK for
 *     NULL, NULL). */
typedef void* (*bpc_alloc_fn)(size_t size, void* user);
typedef void (*bpc_free_fn)(void* ptr, void* user);
BPC_API bpc_status bpc_set_allocator(bpc_alloc_fn alloc, bpc_free_fn free_fn, void* user);

/* The default model directory into out[capacity] (NUL-terminated): $BPC_MODEL_DIR (else $BPC_MODEL) when set,
 * else the first of LIBDIR/../share/bpc/model next to libbpc.so (or BINDIR/../share/bpc/model next to a
 * program linking libbpc.a) that holds a model.json (the layout of cmake --install). BPC_ERR_MODEL naming
 * the directories tried when there is none; BPC_ERR_BUFFER_TOO_SMALL when the path does not fit. */
BPC_API bpc_status bpc_default_model_dir(char* out, size_t capacity);

#ifdef __cplusplus
}
#endif

#endif /* BPC_BPC_H */
