// src/bpc_c_api.cpp - the C API (include/bpc/bpc.h) over bpc::Model / bpc::Context (include/bpc/pipeline.hpp).
// Every entry point catches every exception and turns it into a status + thread-local message.
#include "bpc/bpc.h"

#include <cmath>
#include <cstring>
#include <exception>
#include <mutex>
#include <new>
#include <string>
#include <vector>

#include "bpc/core/io.hpp"
#include "bpc/pipeline.hpp"
#include "bpc/skeleton/gltf.hpp"

// The allocator hook of the shared library (src/shared/alloc_wrap.cpp, linked into libbpc.so only, whose malloc /
// free calls it binds with --wrap); a null address in the static library (bpc_set_allocator: unsupported).
extern "C" __attribute__((weak, visibility("hidden"))) int bpc_detail_install_allocator(bpc_alloc_fn, bpc_free_fn,
                                                                                         void*);

struct bpc_model {
  bpc::Model model;
};
// A context holds the model through bpc::Context's shared copy (never a pointer to the bpc_model), so it stays
// valid when the caller frees the model first.
struct bpc_context {
  bpc::Context ctx;
  bpc::GenerateParams params;  // reused: its Mats keep their storage between calls
};

namespace {

thread_local std::string g_error;

// The process-wide log callback (bpc_set_log_callback).
std::mutex g_log_mutex;
bpc_log_fn g_log_fn = nullptr;
void* g_log_user = nullptr;

void log_message(bpc_log_level level, const std::string& msg) {
  bpc_log_fn fn;
  void* user;
  {
    std::lock_guard<std::mutex> lock(g_log_mutex);
    fn = g_log_fn;
    user = g_log_user;
  }
  if (fn) fn(level, msg.c_str(), user);
}

bool logging() {
  std::lock_guard<std::mutex> lock(g_log_mutex);
  return g_log_fn != nullptr;
}

bpc_status set_error(bpc_status s, const std::string& msg) {
  g_error = msg;
  log_message(BPC_LOG_ERROR, msg);
  return s;
}

// Runs f() (which returns a status or throws); bpc::Error maps to `on_error`.
template <class F>
bpc_status guarded(bpc_status on_error, F&& f) {
  try {
    return f();
  } catch (const bpc::Cancelled& e) {
    return set_error(BPC_ERR_CANCELLED, e.what());
  } catch (const bpc::Error& e) {
    return set_error(on_error, e.what());
  } catch (const std::bad_alloc&) {
    return set_error(BPC_ERR_OUT_OF_MEMORY, "out of memory");
  } catch (const std::exception& e) {
    return set_error(BPC_ERR_INTERNAL, std::string("internal error: ") + e.what());
  } catch (...) {
    return set_error(BPC_ERR_INTERNAL, "internal error: unknown exception");
  }
}

#define BPC_REQUIRE(ptr, fn, name)                                                            \
  do {                                                                                        \
    if (!(ptr)) return set_error(BPC_ERR_INVALID_ARGUMENT, std::string(fn) + ": " name " is NULL"); \
  } while (0)

// The int a caller stored in an enum-typed field or argument. C lets any int in; C++ may not load a value outside
// the enumerators' range as the enum type (UB), so the bytes are read as an int and range-checked as one.
template <class E>
int enum_int(const E& e) {
  static_assert(sizeof(E) == sizeof(int), "C enums are int-sized");
  int v;
  std::memcpy(&v, &e, sizeof v);
  return v;
}

bpc::SamplerKind to_kind(int s) {
  switch (s) {
    case BPC_SAMPLER_LCM: return bpc::SamplerKind::LCM;
    case BPC_SAMPLER_DDIM: return bpc::SamplerKind::DDIM;
    case BPC_SAMPLER_FLOW: return bpc::SamplerKind::Flow;
    default: break;
  }
  bpc::fail("unknown sampler ", s, " (BPC_SAMPLER_LCM, BPC_SAMPLER_DDIM or BPC_SAMPLER_FLOW)");
}

// A caller's phase struct -> PhaseParams (copies), with checks.
bpc::phase::PhaseParams phase_from_c(const bpc::Model& m, const bpc_phase* p, const char* fn) {
  BPC_CHECK(p->A && p->F && p->S && p->B, fn, ": a phase parameter buffer (A, F, S or B) is NULL");
  BPC_CHECK(p->n_frames >= 1 && p->n_frames <= 100000, fn, ": phase n_frames ", p->n_frames, " is out of range");
  BPC_CHECK(p->n_parts == m.phase_parts() && p->n_channels == m.phase_channels(), fn, ": phase has ", p->n_parts,
            " parts x ", p->n_channels, " channels, the model ", m.phase_parts(), " x ", m.phase_channels());
  bpc::phase::PhaseParams out(p->n_frames, p->n_parts, p->n_channels);
  const size_t n = static_cast<size_t>(out.A.size());
  std::memcpy(out.A.data(), p->A, n * sizeof(float));
  std::memcpy(out.F.data(), p->F, n * sizeof(float));
  std::memcpy(out.S.data(), p->S, n * sizeof(float));
  std::memcpy(out.B.data(), p->B, n * sizeof(float));
  return out;
}

void phase_to_c(const bpc::phase::PhaseParams& p, bpc_phase* out, const char* fn) {
  BPC_CHECK(out->A && out->F && out->S && out->B, fn, ": an output phase buffer (A, F, S or B) is NULL");
  const size_t n = static_cast<size_t>(p.A.size());
  std::memcpy(out->A, p.A.data(), n * sizeof(float));
  std::memcpy(out->F, p.F.data(), n * sizeof(float));
  std::memcpy(out->S, p.S.data(), n * sizeof(float));
  std::memcpy(out->B, p.B.data(), n * sizeof(float));
  out->n_frames = p.n_frames();
  out->n_parts = p.n_parts;
  out->n_channels = p.n_channels;
}

std::vector<bpc::phase::PhaseEdit> edits_from_c(const bpc::Model& m, const char* const* edits, int n_edits,
                                                 const bpc_edit* structs, int n_structs, const char* fn) {
  BPC_CHECK(n_edits >= 0 && n_structs >= 0, fn, ": negative edit count");
  BPC_CHECK(n_edits == 0 || edits, fn, ": edits is NULL but n_edits is ", n_edits);
  BPC_CHECK(n_structs == 0 || structs, fn, ": edit_structs is NULL but n_structs is ", n_structs);
  std::vector<bpc::phase::PhaseEdit> out;
  for (int i = 0; i < n_edits; ++i) {
    BPC_CHECK(edits[i], fn, ": edit string ", i, " is NULL");
    out.push_back(bpc::phase::parse_edit(edits[i], m.body_parts()));
  }
  for (int i = 0; i < n_structs; ++i) {
    const bpc_edit& s = structs[i];
    BPC_CHECK(s.part, fn, ": edit struct ", i, ": part is NULL");
    bpc::phase::PhaseEdit e;
    e.part = s.part;
    m.body_parts().resolve(e.part);  // "unknown body part 'x' (known: ...)"
    e.kind = s.kind;
    if (s.channel >= 0) e.channel = s.channel;
    BPC_CHECK(s.channel >= -1, fn, ": edit struct ", i, ": channel ", s.channel, " (use -1 for all channels)");
    e.value = s.value;
    if (s.end >= 0) {
      e.start = s.start;
      e.end = s.end;
    }
    e.blend = s.blend;
    out.push_back(e);
  }
  return out;
}

// Engine hooks' logging: a model loaded (info), the unknown words of a generated prompt (warning).
void log_loaded(const bpc_model& m) {
  if (!logging()) return;
  log_message(BPC_LOG_INFO, "loaded model '" + m.model.name() + "' from '" + m.model.dir() + "' (" +
                                std::to_string(m.model.components().size()) + " components)");
}
void warn_unknown_words(const bpc::Model& m, const std::string& text) {
  if (!logging()) return;
  const bpc::TextReading r = m.read_text(text);
  for (const auto& mw : r.mapped) log_message(BPC_LOG_INFO, "mapped " + mw.first + " -> " + mw.second);
  std::string list;
  for (const auto& w : r.unknown) list += (list.empty() ? "" : ", ") + w;
  if (!list.empty()) log_message(BPC_LOG_WARNING, "unknown words generated as <unk>: " + list);
}
std::string mappings_string(const bpc::TextReading& r) {
  std::string list;
  for (const auto& mw : r.mapped) list += (list.empty() ? "" : " ") + mw.first + "->" + mw.second;
  return list;
}

// Copies `s` with its NUL into out[capacity]; BPC_ERR_BUFFER_TOO_SMALL when it does not fit.
bpc_status copy_string(const std::string& s, char* out, size_t capacity, const char* fn) {
  if (capacity < s.size() + 1)
    return set_error(BPC_ERR_BUFFER_TOO_SMALL, std::string(fn) + ": needs " + std::to_string(s.size() + 1) +
                                                   " bytes, capacity is " + std::to_string(capacity));
  std::memcpy(out, s.c_str(), s.size() + 1);
  return BPC_OK;
}

size_t output_size(const bpc_context* ctx, int which) {
  if (!ctx || !ctx->ctx.has_last()) return 0;
  const auto& m = ctx->ctx.last();
  const size_t T = static_cast<size_t>(m.n_frames());
  const size_t J = static_cast<size_t>(ctx->ctx.model().n_joints()), D = static_cast<size_t>(ctx->ctx.model().n_features());
  switch (which) {
    case BPC_OUTPUT_FEATURES:
    case BPC_OUTPUT_FEATURES_NORM: return T * D;
    case BPC_OUTPUT_JOINTS: return T * J * 3;
    case BPC_OUTPUT_ROTATIONS: return T * J * 4;
    default: return 0;
  }
}

// A caller's string as text: valid UTF-8 (a NUL cannot occur inside a C string; the C++ check covers
// std::string callers).
std::string text_from_c(const char* s, const char* fn) {
  std::string t(s);
  bpc::check_text(t, std::string(fn) + ": text");
  return t;
}

}  // namespace

extern "C" {

const char* bpc_version(void) { return bpc::version(); }
const char* bpc_last_error(void) { return g_error.c_str(); }

const char* bpc_status_name(bpc_status status) {
  switch (enum_int(status)) {
    case BPC_OK: return "BPC_OK";
    case BPC_ERR_INVALID_ARGUMENT: return "BPC_ERR_INVALID_ARGUMENT";
    case BPC_ERR_MODEL: return "BPC_ERR_MODEL";
    case BPC_ERR_IO: return "BPC_ERR_IO";
    case BPC_ERR_UNSUPPORTED: return "BPC_ERR_UNSUPPORTED";
    case BPC_ERR_BUFFER_TOO_SMALL: return "BPC_ERR_BUFFER_TOO_SMALL";
    case BPC_ERR_NO_MOTION: return "BPC_ERR_NO_MOTION";
    case BPC_ERR_OUT_OF_MEMORY: return "BPC_ERR_OUT_OF_MEMORY";
    case BPC_ERR_INTERNAL: return "BPC_ERR_INTERNAL";
    case BPC_ERR_CANCELLED: return "BPC_ERR_CANCELLED";
    default: return "BPC_ERR_UNKNOWN";
  }
}

bpc_status bpc_model_load(const char* dir, bpc_model** out) {
  BPC_REQUIRE(out, "bpc_model_load", "out");
  *out = nullptr;
  BPC_REQUIRE(dir, "bpc_model_load", "dir");
  return guarded(BPC_ERR_MODEL, [&] {
    *out = new bpc_model{bpc::Model::load(dir)};
    log_loaded(**out);
    return BPC_OK;
  });
}

void bpc_model_free(bpc_model* model) { delete model; }

bpc_status bpc_model_get_info(const bpc_model* model, bpc_model_info* info) {
  BPC_REQUIRE(model, "bpc_model_get_info", "model");
  BPC_REQUIRE(info, "bpc_model_get_info", "info");
  return guarded(BPC_ERR_INTERNAL, [&] {
    const bpc::Model& m = model->model;
    bpc_model_info i;
    std::memset(&i, 0, sizeof i);
    i.name = m.name().c_str();
    i.format_version = m.format_version();
    i.max_frames = m.max_frames();
    i.n_features = m.n_features();
    i.n_joints = m.n_joints();
    i.text_dim = m.text_dim();
    i.max_words = m.max_words();
    i.n_latent = m.n_latent();
    i.latent_dim = m.latent_dim();
    i.fps = m.fps();
    i.has_lcm = m.has_sampler(bpc::SamplerKind::LCM);
    i.has_ddim = m.has_sampler(bpc::SamplerKind::DDIM);
    i.has_flow = m.has_sampler(bpc::SamplerKind::Flow);
    i.has_control_lcm = m.has_control(bpc::SamplerKind::LCM);
    i.has_control_flow = m.has_control(bpc::SamplerKind::Flow);
    i.has_phase_extractor = m.has_phase_extractor();
    i.phase_parts = m.phase_parts();
    i.phase_channels = m.phase_channels();
    i.phase_with_offset = m.phase_with_offset();
    i.manifold_width = m.manifold_width();
    i.n_components = static_cast<int>(m.components().size());
    i.frames_per_token = m.frames_per_token();
    i.max_frames_windowed = m.frames_per_token() > 0 ? bpc::kMaxLongFrames : m.max_frames();
    *info = i;
    return BPC_OK;
  });
}

bpc_status bpc_context_create(const bpc_model* model, bpc_context** out) {
  BPC_REQUIRE(out, "bpc_context_create", "out");
  *out = nullptr;
  BPC_REQUIRE(model, "bpc_context_create", "model");
  return guarded(BPC_ERR_INTERNAL, [&] {
    *out = new bpc_context{bpc::Context(model->model), bpc::GenerateParams{}};
    return BPC_OK;
  });
}

void bpc_context_free(bpc_context* ctx) { delete ctx; }

size_t bpc_noise_size(const bpc_model* model, int n_frames) {
  if (!model || n_frames < 1 || n_frames > model->model.max_frames()) return 0;
  return static_cast<size_t>(model->model.latent_tokens(n_frames)) * static_cast<size_t>(model->model.latent_dim());
}

size_t bpc_phase_size(const bpc_model* model, int n_frames) {
  if (!model || n_frames < 1) return 0;
  return static_cast<size_t>(n_frames) * static_cast<size_t>(model->model.phase_parts()) *
         static_cast<size_t>(model->model.phase_channels());
}

bpc_status bpc_apply_edits(const bpc_model* model, const bpc_phase* params, const char* const* edits, int n_edits,
                           const bpc_edit* edit_structs, int n_structs, bpc_phase* out_params, float* manifold,
                           size_t manifold_capacity) {
  BPC_REQUIRE(model, "bpc_apply_edits", "model");
  BPC_REQUIRE(params, "bpc_apply_edits", "params");
  return guarded(BPC_ERR_INVALID_ARGUMENT, [&] {
    const bpc::Model& m = model->model;
    if (m.phase_channels() == 0) return set_error(BPC_ERR_UNSUPPORTED, "bpc_apply_edits: the model has no phase model");
    const auto p = phase_from_c(m, params, "bpc_apply_edits");
    const auto ed = m.edit_params(p, edits_from_c(m, edits, n_edits, edit_structs, n_structs, "bpc_apply_edits"));
    if (manifold) {
      const bpc::Mat man = m.manifold(ed);
      if (manifold_capacity < static_cast<size_t>(man.size()))
        return set_error(BPC_ERR_BUFFER_TOO_SMALL, "bpc_apply_edits: the manifold needs " + std::to_string(man.size()) +
                                                       " floats, capacity is " + std::to_string(manifold_capacity));
      std::memcpy(manifold, man.data(), sizeof(float) * static_cast<size_t>(man.size()));
    }
    if (out_params) phase_to_c(ed, out_params, "bpc_apply_edits");
    return BPC_OK;
  });
}

bpc_status bpc_phase_manifold(const bpc_model* model, const bpc_phase* params, float* manifold, size_t capacity) {
  BPC_REQUIRE(manifold, "bpc_phase_manifold", "manifold");
  return bpc_apply_edits(model, params, nullptr, 0, nullptr, 0, nullptr, manifold, capacity);
}

bpc_status bpc_edit_motion(bpc_context* ctx, const char* const* edits, int n_edits, const bpc_edit* edit_structs,
                           int n_structs) {
  BPC_REQUIRE(ctx, "bpc_edit_motion", "ctx");
  if (!ctx->ctx.has_last()) return set_error(BPC_ERR_NO_MOTION, "bpc_edit_motion: no motion generated yet");
  return guarded(BPC_ERR_INVALID_ARGUMENT, [&] {
    const bpc::Model& m = ctx->ctx.model();
    ctx->ctx.edit_last(edits_from_c(m, edits, n_edits, edit_structs, n_structs, "bpc_edit_motion"));
    return BPC_OK;
  });
}

bpc_generate_params bpc_generate_default_params(void) {
  bpc_generate_params p;
  std::memset(&p, 0, sizeof p);
  p.n_frames = 120;
  p.seed = 0;
  p.sampler = BPC_SAMPLER_LCM;
  p.steps = 0;
  p.guidance = -1.0;
  p.strength = -1.0;
  p.late_guidance = -1.0;
  p.late_guidance_t = -1.0;
  p.autoguidance = -1.0;
  return p;
}

bpc_status bpc_generate(bpc_context* ctx, const bpc_generate_params* params) {
  BPC_REQUIRE(ctx, "bpc_generate", "ctx");
  BPC_REQUIRE(params, "bpc_generate", "params");
  return guarded(BPC_ERR_INVALID_ARGUMENT, [&] {
    const bpc::Model& m = ctx->ctx.model();
    const bpc_generate_params& c = *params;
    bpc::GenerateParams& p = ctx->params;  // scratch: every field is set below, before use
    if (!c.text_embedding && !c.text && !c.timeline)
      return set_error(BPC_ERR_INVALID_ARGUMENT,
                       "bpc_generate: neither text nor text_embedding nor timeline given (all NULL)");
    if (c.timeline && (c.text || c.text_embedding))
      return set_error(BPC_ERR_INVALID_ARGUMENT, "bpc_generate: give either text / text_embedding or a timeline, not both");
    if (c.timeline && (c.n_timeline < 1 || c.n_timeline > 100000))
      return set_error(BPC_ERR_INVALID_ARGUMENT, "bpc_generate: n_timeline is " + std::to_string(c.n_timeline) +
                                                     " (1 .. 100000 segments with a timeline)");
    if (!c.timeline && c.n_timeline != 0)
      return set_error(BPC_ERR_INVALID_ARGUMENT, "bpc_generate: n_timeline is " + std::to_string(c.n_timeline) +
                                                     " but timeline is NULL");
    p.timeline.clear();
    for (int i = 0; c.timeline && i < c.n_timeline; ++i) {
      if (!c.timeline[i].text)
        return set_error(BPC_ERR_INVALID_ARGUMENT, "bpc_generate: timeline[" + std::to_string(i) + "].text is NULL");
      bpc::TimelineSegment seg;
      seg.start_frame = c.timeline[i].start_frame;
      seg.text = text_from_c(c.timeline[i].text, "bpc_generate");
      p.timeline.push_back(std::move(seg));
    }
    if (!c.prefix_features && c.prefix_frames != 0)
      return set_error(BPC_ERR_INVALID_ARGUMENT, "bpc_generate: prefix_frames is " + std::to_string(c.prefix_frames) +
                                                     " but prefix_features is NULL");
    if (c.prefix_features) {
      if (c.prefix_frames < 1 || c.prefix_frames > bpc::kMaxLongFrames)
        return set_error(BPC_ERR_INVALID_ARGUMENT, "bpc_generate: prefix_frames is " + std::to_string(c.prefix_frames) +
                                                       " (1 .. " + std::to_string(bpc::kMaxLongFrames) + ")");
      p.prefix.resize(c.prefix_frames, m.n_features());
      std::memcpy(p.prefix.data(), c.prefix_features, sizeof(float) * static_cast<size_t>(p.prefix.size()));
    } else {
      p.prefix.resize(0, 0);
    }
    p.overlap_frames = c.overlap_frames;
    p.transition_frames = c.transition_frames;
    p.inpaint = true;
    p.sampler = to_kind(enum_int(c.sampler));
    if (!m.has_sampler(p.sampler))
      return set_error(BPC_ERR_UNSUPPORTED, std::string("bpc_generate: the model has no ") +
                                                bpc::sampler_kind_name(p.sampler) + " sampler");
    p.n_frames = c.n_frames;
    p.seed = c.seed;
    if (c.steps < 0) return set_error(BPC_ERR_INVALID_ARGUMENT, "bpc_generate: steps must be >= 0 (0 = default)");
    p.steps = c.steps;
    // Optional settings: < 0 = the model's default, NaN is an error; the pipeline checks the rest (e.g. the
    // flow-only ones under another sampler).
    const struct {
      double value;
      const char* name;
      std::optional<double>* field;
    } optional_settings[] = {{c.guidance, "guidance", &p.guidance},
                             {c.strength, "strength", &p.strength},
                             {c.late_guidance, "late_guidance", &p.late_guidance},
                             {c.late_guidance_t, "late_guidance_t", &p.late_guidance_t},
                             {c.autoguidance, "autoguidance", &p.autoguidance}};
    for (const auto& o : optional_settings) {
      if (std::isnan(o.value))
        return set_error(BPC_ERR_INVALID_ARGUMENT, std::string("bpc_generate: ") + o.name + " is NaN");
      *o.field = o.value < 0 ? std::nullopt : std::optional<double>(o.value);
    }
    if (c.timeline) {
      p.embedding.resize(0, 0);
      p.text.clear();
    } else if (c.text_embedding) {
      if (c.text_embedding_size != m.text_dim())
        return set_error(BPC_ERR_INVALID_ARGUMENT, "bpc_generate: text_embedding_size is " +
                                                       std::to_string(c.text_embedding_size) + ", the model takes " +
                                                       std::to_string(m.text_dim()));
      p.embedding.resize(1, m.text_dim());
      std::memcpy(p.embedding.data(), c.text_embedding, sizeof(float) * static_cast<size_t>(m.text_dim()));
      p.text.clear();
    } else {
      p.embedding.resize(0, 0);
      p.text = text_from_c(c.text, "bpc_generate");
    }
    if (c.initial_noise && (c.timeline || c.prefix_features || c.n_frames > m.max_frames()))
      return set_error(BPC_ERR_INVALID_ARGUMENT, "bpc_generate: initial_noise is for single-window generations (n_frames <= " +
                                                     std::to_string(m.max_frames()) + ", no timeline)");
    if (c.initial_noise) {
      const int tokens = m.latent_tokens(c.n_frames);  // throws (invalid argument) for n_frames out of range
      const int n = tokens * m.latent_dim();
      if (c.initial_noise_size != n)
        return set_error(BPC_ERR_INVALID_ARGUMENT, "bpc_generate: initial_noise_size is " +
                                                       std::to_string(c.initial_noise_size) + ", the latent of " +
                                                       std::to_string(c.n_frames) + " frames has " +
                                                       std::to_string(n) + " values");
      p.initial_noise.resize(tokens, m.latent_dim());
      std::memcpy(p.initial_noise.data(), c.initial_noise, sizeof(float) * static_cast<size_t>(n));
    } else {
      p.initial_noise.resize(0, 0);
    }
    if (c.control_manifold || c.control_phase) {
      if (!m.has_control(p.sampler))
        return set_error(BPC_ERR_UNSUPPORTED, std::string("bpc_generate: the model has no Phase ControlNet for the ") +
                                                  bpc::sampler_kind_name(p.sampler) + " sampler");
    }
    if (c.control_manifold) {
      // Sizes checked before the buffer is resized: an absurd size must not reach the allocator.
      if (c.control_frames != c.n_frames)
        return set_error(BPC_ERR_INVALID_ARGUMENT, "bpc_generate: control phase has " +
                                                       std::to_string(c.control_frames) + " frames, generating " +
                                                       std::to_string(c.n_frames));
      if (c.control_width != m.manifold_width())
        return set_error(BPC_ERR_INVALID_ARGUMENT, "bpc_generate: control phase has " +
                                                       std::to_string(c.control_width) +
                                                       " columns, the model's phase manifold has " +
                                                       std::to_string(m.manifold_width()));
      p.control.resize(c.control_frames, c.control_width);
      std::memcpy(p.control.data(), c.control_manifold, sizeof(float) * static_cast<size_t>(p.control.size()));
    } else if (c.control_phase) {
      const auto ph = phase_from_c(m, c.control_phase, "bpc_generate");
      p.control = m.manifold(m.edit_params(ph, edits_from_c(m, c.edits, c.n_edits, nullptr, 0, "bpc_generate")));
    } else {
      if (c.n_edits > 0)
        return set_error(BPC_ERR_INVALID_ARGUMENT, "bpc_generate: edits given without a control_phase to apply them to");
      p.control.resize(0, 0);
    }
    ctx->ctx.generate(p);
    if (c.timeline)
      for (const auto& seg : p.timeline) warn_unknown_words(m, seg.text);
    else if (!c.text_embedding)
      warn_unknown_words(m, p.text);
    return BPC_OK;
  });
}

bpc_status bpc_embed(bpc_context* ctx, const char* text, float* out, size_t capacity) {
  BPC_REQUIRE(ctx, "bpc_embed", "ctx");
  BPC_REQUIRE(text, "bpc_embed", "text");
  BPC_REQUIRE(out, "bpc_embed", "out");
  return guarded(BPC_ERR_INVALID_ARGUMENT, [&] {
    const bpc::Mat e = ctx->ctx.embed(text_from_c(text, "bpc_embed"));
    if (capacity < static_cast<size_t>(e.size()))
      return set_error(BPC_ERR_BUFFER_TOO_SMALL, "bpc_embed: the embedding needs " + std::to_string(e.size()) +
                                                     " floats, capacity is " + std::to_string(capacity));
    std::memcpy(out, e.data(), sizeof(float) * static_cast<size_t>(e.size()));
    return BPC_OK;
  });
}

int bpc_motion_frames(const bpc_context* ctx) { return ctx && ctx->ctx.has_last() ? ctx->ctx.last().n_frames() : 0; }

size_t bpc_output_size(const bpc_context* ctx, bpc_output which) { return output_size(ctx, enum_int(which)); }

bpc_status bpc_get_output(const bpc_context* ctx, bpc_output which, float* out, size_t capacity) {
  BPC_REQUIRE(ctx, "bpc_get_output", "ctx");
  BPC_REQUIRE(out, "bpc_get_output", "out");
  if (!ctx->ctx.has_last()) return set_error(BPC_ERR_NO_MOTION, "bpc_get_output: no motion generated yet");
  const auto& m = ctx->ctx.last();
  const bpc::Mat* src = nullptr;
  const int w = enum_int(which);
  switch (w) {
    case BPC_OUTPUT_FEATURES: src = &m.features; break;
    case BPC_OUTPUT_FEATURES_NORM: src = &m.features_norm; break;
    case BPC_OUTPUT_JOINTS: src = &m.positions; break;
    case BPC_OUTPUT_ROTATIONS: src = &m.rotations; break;
    default: return set_error(BPC_ERR_INVALID_ARGUMENT, "bpc_get_output: unknown output " + std::to_string(w));
  }
  const size_t n = output_size(ctx, w);
  if (capacity < n)
    return set_error(BPC_ERR_BUFFER_TOO_SMALL, "bpc_get_output: the output needs " + std::to_string(n) +
                                                   " floats, capacity is " + std::to_string(capacity));
  if (static_cast<size_t>(src->size()) != n) return set_error(BPC_ERR_INTERNAL, "bpc_get_output: output not computed");
  std::memcpy(out, src->data(), sizeof(float) * n);
  return BPC_OK;
}

bpc_status bpc_write_bvh(const bpc_context* ctx, const char* path) {
  BPC_REQUIRE(ctx, "bpc_write_bvh", "ctx");
  BPC_REQUIRE(path, "bpc_write_bvh", "path");
  if (!ctx->ctx.has_last()) return set_error(BPC_ERR_NO_MOTION, "bpc_write_bvh: no motion generated yet");
  return guarded(BPC_ERR_IO, [&] {
    ctx->ctx.model().write_bvh(path, ctx->ctx.last());
    return BPC_OK;
  });
}

bpc_status bpc_write_json(const bpc_context* ctx, const char* path) {
  BPC_REQUIRE(ctx, "bpc_write_json", "ctx");
  BPC_REQUIRE(path, "bpc_write_json", "path");
  if (!ctx->ctx.has_last()) return set_error(BPC_ERR_NO_MOTION, "bpc_write_json: no motion generated yet");
  return guarded(BPC_ERR_IO, [&] {
    ctx->ctx.model().write_json(path, ctx->ctx.last());
    return BPC_OK;
  });
}

bpc_status bpc_extract_phase(bpc_context* ctx, const float* features, int n_frames, int normalised, bpc_phase* out) {
  BPC_REQUIRE(ctx, "bpc_extract_phase", "ctx");
  BPC_REQUIRE(out, "bpc_extract_phase", "out");
  return guarded(BPC_ERR_INVALID_ARGUMENT, [&] {
    const bpc::Model& m = ctx->ctx.model();
    if (!m.has_phase_extractor())
      return set_error(BPC_ERR_UNSUPPORTED, "bpc_extract_phase: the model has no phase extractor");
    bpc::phase::PhaseParams p;
    if (!features) {
      if (!ctx->ctx.has_last()) return set_error(BPC_ERR_NO_MOTION, "bpc_extract_phase: no motion generated yet");
      p = ctx->ctx.extract_phase();
    } else {
      if (n_frames < 1) return set_error(BPC_ERR_INVALID_ARGUMENT, "bpc_extract_phase: n_frames must be >= 1");
      const bpc::ConstMatMap f(features, n_frames, m.n_features());
      if (normalised) {
        p = ctx->ctx.extract_phase(f);
      } else {
        if (!f.allFinite()) return set_error(BPC_ERR_INVALID_ARGUMENT, "bpc_extract_phase: the features contain NaN or infinity");
        p = ctx->ctx.extract_phase(m.normalise(f));
      }
    }
    phase_to_c(p, out, "bpc_extract_phase");
    return BPC_OK;
  });
}

bpc_status bpc_load_bvh_features(const bpc_model* model, const char* path, float* out, size_t capacity, int* n_frames) {
  BPC_REQUIRE(model, "bpc_load_bvh_features", "model");
  BPC_REQUIRE(path, "bpc_load_bvh_features", "path");
  BPC_REQUIRE(n_frames, "bpc_load_bvh_features", "n_frames");
  return guarded(BPC_ERR_IO, [&] {
    const bpc::Mat f = model->model.load_bvh_features(path);
    *n_frames = static_cast<int>(f.rows());
    if (!out) return BPC_OK;
    if (capacity < static_cast<size_t>(f.size()))
      return set_error(BPC_ERR_BUFFER_TOO_SMALL, "bpc_load_bvh_features: the features need " + std::to_string(f.size()) +
                                                     " floats, capacity is " + std::to_string(capacity));
    std::memcpy(out, f.data(), sizeof(float) * static_cast<size_t>(f.size()));
    return BPC_OK;
  });
}

// ---- engine hooks ---------------------------------------------------------------------------------------

bpc_status bpc_write_gltf(const bpc_context* ctx, const char* path) {
  BPC_REQUIRE(ctx, "bpc_write_gltf", "ctx");
  BPC_REQUIRE(path, "bpc_write_gltf", "path");
  if (!ctx->ctx.has_last()) return set_error(BPC_ERR_NO_MOTION, "bpc_write_gltf: no motion generated yet");
  if (bpc::skel::gltf_file_kind(path) == bpc::skel::GltfFile::None)
    return set_error(BPC_ERR_INVALID_ARGUMENT, std::string("bpc_write_gltf: '") + path + "' must end in .gltf or .glb");
  return guarded(BPC_ERR_IO, [&] {
    ctx->ctx.model().write_gltf(path, ctx->ctx.last());
    return BPC_OK;
  });
}

bpc_status bpc_write_bvh_units(const bpc_context* ctx, const char* path, int units_metres) {
  BPC_REQUIRE(ctx, "bpc_write_bvh_units", "ctx");
  BPC_REQUIRE(path, "bpc_write_bvh_units", "path");
  if (!ctx->ctx.has_last()) return set_error(BPC_ERR_NO_MOTION, "bpc_write_bvh_units: no motion generated yet");
  return guarded(BPC_ERR_IO, [&] {
    ctx->ctx.model().write_bvh(path, ctx->ctx.last(), units_metres != 0);
    return BPC_OK;
  });
}

const char* bpc_model_joint_name(const bpc_model* model, int joint) {
  if (!model || joint < 0 || joint >= model->model.n_joints()) return nullptr;
  return model->model.skeleton().names[static_cast<size_t>(joint)].c_str();
}

bpc_status bpc_model_get_skeleton(const bpc_model* model, int* parents, size_t parents_capacity, float* offsets,
                                  size_t offsets_capacity) {
  BPC_REQUIRE(model, "bpc_model_get_skeleton", "model");
  return guarded(BPC_ERR_INTERNAL, [&] {
    const bpc::skel::Skeleton& s = model->model.skeleton();
    const size_t J = static_cast<size_t>(s.n_joints());
    if (parents && parents_capacity < J)
      return set_error(BPC_ERR_BUFFER_TOO_SMALL, "bpc_model_get_skeleton: parents needs " + std::to_string(J) +
                                                     " ints, capacity is " + std::to_string(parents_capacity));
    if (offsets && offsets_capacity < 3 * J)
      return set_error(BPC_ERR_BUFFER_TOO_SMALL, "bpc_model_get_skeleton: offsets needs " + std::to_string(3 * J) +
                                                     " floats, capacity is " + std::to_string(offsets_capacity));
    for (size_t j = 0; j < J; ++j) {
      if (parents) parents[j] = s.parents[j];
      if (offsets)
        for (int c = 0; c < 3; ++c) offsets[3 * j + static_cast<size_t>(c)] = static_cast<float>(s.offsets[j][c]);
    }
    return BPC_OK;
  });
}

bpc_status bpc_text_unknown_words(const bpc_model* model, const char* text, char* out, size_t capacity, int* n_words,
                                  size_t* size) {
  BPC_REQUIRE(model, "bpc_text_unknown_words", "model");
  BPC_REQUIRE(text, "bpc_text_unknown_words", "text");
  return guarded(BPC_ERR_INVALID_ARGUMENT, [&] {
    const std::vector<std::string> words = model->model.unknown_words(text);
    std::string list;
    for (const auto& w : words) list += (list.empty() ? "" : " ") + w;
    if (n_words) *n_words = static_cast<int>(words.size());
    if (size) *size = list.size() + 1;
    return out ? copy_string(list, out, capacity, "bpc_text_unknown_words") : BPC_OK;
  });
}

bpc_status bpc_text_read(const bpc_model* model, const char* text, char* out, size_t capacity, int* n_mapped,
                         int* n_known, size_t* size) {
  BPC_REQUIRE(model, "bpc_text_read", "model");
  BPC_REQUIRE(text, "bpc_text_read", "text");
  return guarded(BPC_ERR_INVALID_ARGUMENT, [&] {
    const bpc::TextReading r = model->model.read_text(text_from_c(text, "bpc_text_read"));
    const std::string read = r.text();
    if (n_mapped) *n_mapped = static_cast<int>(r.mapped.size());
    if (n_known) *n_known = r.known;
    if (size) *size = read.size() + 1;
    return out ? copy_string(read, out, capacity, "bpc_text_read") : BPC_OK;
  });
}

bpc_status bpc_text_mappings(const bpc_model* model, const char* text, char* out, size_t capacity, int* n,
                             size_t* size) {
  BPC_REQUIRE(model, "bpc_text_mappings", "model");
  BPC_REQUIRE(text, "bpc_text_mappings", "text");
  return guarded(BPC_ERR_INVALID_ARGUMENT, [&] {
    const bpc::TextReading r = model->model.read_text(text_from_c(text, "bpc_text_mappings"));
    const std::string list = mappings_string(r);
    if (n) *n = static_cast<int>(r.mapped.size());
    if (size) *size = list.size() + 1;
    return out ? copy_string(list, out, capacity, "bpc_text_mappings") : BPC_OK;
  });
}

bpc_status bpc_split_then(const char* text, char* out, size_t capacity, int* n_parts, size_t* size) {
  BPC_REQUIRE(text, "bpc_split_then", "text");
  return guarded(BPC_ERR_INVALID_ARGUMENT, [&] {
    const std::vector<std::string> parts = bpc::split_then(text_from_c(text, "bpc_split_then"));
    std::string joined;  // each part with its NUL
    for (const std::string& part : parts) joined.append(part).push_back('\0');
    if (n_parts) *n_parts = static_cast<int>(parts.size());
    if (size) *size = joined.size();
    if (!out) return BPC_OK;
    if (capacity < joined.size())
      return set_error(BPC_ERR_BUFFER_TOO_SMALL, "bpc_split_then: needs " + std::to_string(joined.size()) +
                                                     " bytes, capacity is " + std::to_string(capacity));
    std::memcpy(out, joined.data(), joined.size());
    return BPC_OK;
  });
}

bpc_status bpc_context_set_threads(bpc_context* ctx, int n_threads) {
  BPC_REQUIRE(ctx, "bpc_context_set_threads", "ctx");
  if (n_threads < 0)
    return set_error(BPC_ERR_INVALID_ARGUMENT, "bpc_context_set_threads: n_threads is " + std::to_string(n_threads) +
                                                   " (0 = the OpenMP default, else >= 1)");
  return guarded(BPC_ERR_INVALID_ARGUMENT, [&] {
    ctx->ctx.set_threads(n_threads);
    return BPC_OK;
  });
}

bpc_status bpc_context_set_progress(bpc_context* ctx, bpc_progress_fn fn, void* user) {
  BPC_REQUIRE(ctx, "bpc_context_set_progress", "ctx");
  return guarded(BPC_ERR_INTERNAL, [&] {
    if (!fn)
      ctx->ctx.set_progress(nullptr);
    else
      ctx->ctx.set_progress([fn, user](int step, int total) { return fn(step, total, user) == 0; });
    return BPC_OK;
  });
}

void bpc_set_log_callback(bpc_log_fn fn, void* user) {
  std::lock_guard<std::mutex> lock(g_log_mutex);
  g_log_fn = fn;
  g_log_user = user;
}

bpc_status bpc_set_allocator(bpc_alloc_fn alloc, bpc_free_fn free_fn, void* user) {
  if ((alloc == nullptr) != (free_fn == nullptr))
    return set_error(BPC_ERR_INVALID_ARGUMENT, std::string("bpc_set_allocator: ") + (alloc ? "free_fn" : "alloc") +
                                                   " is NULL (give both functions, or both NULL for malloc / free)");
  if (!bpc_detail_install_allocator && !alloc) return BPC_OK;  // malloc / free: what the static library uses
  if (!bpc_detail_install_allocator)
    return set_error(BPC_ERR_UNSUPPORTED,
                     "bpc_set_allocator: this bpc is the static library (libbpc.a), whose allocations are the "
                     "program's own, or a shared library of a platform without the hook; the allocator hook needs "
                     "the shared libbpc.so (BUILD_SHARED_LIBS=ON) on GNU/Linux");
  if (bpc_detail_install_allocator(alloc, free_fn, user) != 0)
    return set_error(BPC_ERR_OUT_OF_MEMORY, "bpc_set_allocator: out of memory");
  return BPC_OK;
}

bpc_status bpc_default_model_dir(char* out, size_t capacity) {
  BPC_REQUIRE(out, "bpc_default_model_dir", "out");
  return guarded(BPC_ERR_MODEL, [&] { return copy_string(bpc::default_model_dir(), out, capacity, "bpc_default_model_dir"); });
}

}  // extern "C"
