// src/pipeline.cpp - bpc::Model / bpc::Context (include/bpc/pipeline.hpp): model directory loading with
// checksums, the generation loop (tools/bpc_ref/pipeline.py Model.generate), phase extraction and edits.
// Compiled once: this is the only translation unit that instantiates the model components for the pipeline.
#include "bpc/pipeline.hpp"

#include <omp.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <fstream>
#include <map>
#include <new>
#include <unordered_map>

#if defined(__unix__) || defined(__APPLE__)
#include <dlfcn.h>
#endif

#include "bpc/core/config.hpp"
#include "bpc/core/io.hpp"
#include "bpc/core/npz.hpp"
#include "bpc/core/weights.hpp"
#include "bpc/model/all.hpp"
#include "bpc/sampler/all.hpp"
#include "bpc/skeleton/all.hpp"

namespace bpc {

const char* version() { return "0.1.0"; }

#ifndef BPC_MODEL_REL_FROM_LIB
#define BPC_MODEL_REL_FROM_LIB "../share/bpc/model"
#endif
#ifndef BPC_MODEL_REL_FROM_BIN
#define BPC_MODEL_REL_FROM_BIN "../share/bpc/model"
#endif

namespace {
// $BPC_MODEL_DIR, else $BPC_MODEL; nullptr when neither is set to a non-empty value.
const char* env_model_dir() {
  for (const char* var : {"BPC_MODEL_DIR", "BPC_MODEL"})
    if (const char* env = std::getenv(var); env && *env) return env;
  return nullptr;
}
}  // namespace

std::vector<std::string> default_model_dirs(const std::string& fallback) {
  namespace fs = std::filesystem;
  if (const char* env = env_model_dir()) return {env};
  std::vector<std::string> dirs;
  auto add = [&](const fs::path& p) {
    std::error_code ec;
    const std::string d = fs::weakly_canonical(p, ec).string();
    if (!d.empty() && std::find(dirs.begin(), dirs.end(), d) == dirs.end()) dirs.push_back(d);
  };
  std::error_code ec;
#if defined(__unix__) || defined(__APPLE__)
  Dl_info info;  // the module that contains this function: libbpc.so, or the program linking libbpc.a
  if (dladdr(reinterpret_cast<void*>(&env_model_dir), &info) && info.dli_fname && *info.dli_fname) {
    const fs::path module = fs::absolute(info.dli_fname, ec);
    if (!ec) {
      add(module.parent_path() / BPC_MODEL_REL_FROM_LIB);
      add(module.parent_path() / BPC_MODEL_REL_FROM_BIN);
    }
  }
#endif
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) add(exe.parent_path() / BPC_MODEL_REL_FROM_BIN);
  if (!fallback.empty()) add(fallback);
  return dirs;
}

std::string default_model_dir(const std::string& fallback) {
  const std::vector<std::string> dirs = default_model_dirs(fallback);
  if (env_model_dir()) return dirs[0];  // an explicit choice: Model::load reports what is wrong with it
  std::string tried;
  for (const auto& d : dirs) {
    std::error_code ec;
    if (std::filesystem::exists(d + "/model.json", ec)) return d;
    tried += (tried.empty() ? "" : ", ") + d;
  }
  fail("no default model: none of the default model directories holds a model.json (tried ", tried,
       "); pass a model directory or set BPC_MODEL_DIR to an exported model directory");
}

namespace detail {

// ---- SHA-256 (FIPS 180-4), for the model.json checksums ------------------------------------------------
class Sha256 {
 public:
  Sha256() { reset(); }
  void update(const unsigned char* p, size_t n) {
    total_ += n;
    while (n > 0) {
      const size_t k = std::min(n, size_t(64) - used_);
      std::memcpy(buf_ + used_, p, k);
      used_ += k, p += k, n -= k;
      if (used_ == 64) block(buf_), used_ = 0;
    }
  }
  std::string hex() {
    const std::uint64_t bits = total_ * 8;
    const unsigned char pad = 0x80, zero = 0;
    update(&pad, 1);
    while (used_ != 56) update(&zero, 1);
    unsigned char len[8];
    for (int i = 0; i < 8; ++i) len[i] = static_cast<unsigned char>(bits >> (56 - 8 * i));
    update(len, 8);
    static const char* digits = "0123456789abcdef";
    std::string out;
    for (std::uint32_t v : h_)
      for (int i = 7; i >= 0; --i) out += digits[(v >> (4 * i)) & 15];
    return out;
  }

 private:
  std::uint32_t h_[8];
  unsigned char buf_[64];
  size_t used_ = 0;
  std::uint64_t total_ = 0;
  void reset() {
    static const std::uint32_t init[8] = {0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a,
                                          0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19};
    std::memcpy(h_, init, sizeof h_);
  }
  static std::uint32_t rotr(std::uint32_t x, int n) { return (x >> n) | (x << (32 - n)); }
  void block(const unsigned char* p) {
    static const std::uint32_t k[64] = {
        0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4, 0xab1c5ed5,
        0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe, 0x9bdc06a7, 0xc19bf174,
        0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f, 0x4a7484aa, 0x5cb0a9dc, 0x76f988da,
        0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7, 0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967,
        0x27b70a85, 0x2e1b2138, 0x4d2c6dfc, 0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85,
        0xa2bfe8a1, 0xa81a664b, 0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070,
        0x19a4c116, 0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
        0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7, 0xc67178f2};
    std::uint32_t w[64];
    for (int i = 0; i < 16; ++i)
      w[i] = (std::uint32_t(p[4 * i]) << 24) | (std::uint32_t(p[4 * i + 1]) << 16) | (std::uint32_t(p[4 * i + 2]) << 8) |
             std::uint32_t(p[4 * i + 3]);
    for (int i = 16; i < 64; ++i) {
      const std::uint32_t s0 = rotr(w[i - 15], 7) ^ rotr(w[i - 15], 18) ^ (w[i - 15] >> 3);
      const std::uint32_t s1 = rotr(w[i - 2], 17) ^ rotr(w[i - 2], 19) ^ (w[i - 2] >> 10);
      w[i] = w[i - 16] + s0 + w[i - 7] + s1;
    }
    std::uint32_t a = h_[0], b = h_[1], c = h_[2], d = h_[3], e = h_[4], f = h_[5], g = h_[6], h = h_[7];
    for (int i = 0; i < 64; ++i) {
      const std::uint32_t t1 = h + (rotr(e, 6) ^ rotr(e, 11) ^ rotr(e, 25)) + ((e & f) ^ (~e & g)) + k[i] + w[i];
      const std::uint32_t t2 = (rotr(a, 2) ^ rotr(a, 13) ^ rotr(a, 22)) + ((a & b) ^ (a & c) ^ (b & c));
      h = g, g = f, f = e, e = d + t1, d = c, c = b, b = a, a = t1 + t2;
    }
    h_[0] += a, h_[1] += b, h_[2] += c, h_[3] += d, h_[4] += e, h_[5] += f, h_[6] += g, h_[7] += h;
  }
};

// The path of a file model.json names, confined to the model directory: a relative name without "..", whose
// real path (symlinks resolved) lies inside the directory (a link to /dev/zero or to another tree is refused).
// The caller reads it with read_regular_file (regular files only, bounded size).
std::string model_file_path(const std::string& dir, const std::string& name, const std::string& what) {
  namespace fs = std::filesystem;
  const fs::path rel(name);
  BPC_CHECK(!name.empty() && rel.is_relative(), what, ": file '", name,
            "' must be a name relative to the model directory");
  for (const auto& part : rel) BPC_CHECK(part != "..", what, ": file '", name, "' leaves the model directory ('..')");
  const std::string path = dir + "/" + name;
  std::error_code ec;
  const fs::path real = fs::canonical(path, ec);
  if (ec) return path;  // missing: read_regular_file says so, naming the file
  const fs::path root = fs::canonical(dir, ec);
  auto r = root.begin();
  for (auto f = real.begin(); r != root.end() && f != real.end() && *r == *f; ++r, ++f) {
  }
  BPC_CHECK(!ec && r == root.end(), what, ": '", path, "' resolves to '", real.string(),
            "', outside the model directory");
  return path;
}

std::string sha256_hex(const std::string& bytes) {
  Sha256 s;
  s.update(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size());
  return s.hex();
}

int kind_index(SamplerKind k) { return k == SamplerKind::DDIM ? 0 : k == SamplerKind::LCM ? 1 : 2; }

bool all_finite(const MatRef& m) { return m.size() == 0 || m.allFinite(); }

struct ModelImpl {
  std::string dir, name;
  int format_version = 0;
  std::vector<ComponentInfo> comps;
  SamplingDefaults defaults;
  skel::Skeleton skeleton;
  RowVec mean, std_;
  model::MotionVAE vae;
  model::TextEncoder text;
  model::Vocabulary vocab;
  std::unique_ptr<model::Denoiser> den[3];          // ddim (denoiser_ddpm), lcm, flow
  std::unique_ptr<model::PhaseControlNet> cn[3];    // -, controlnet_lcm, controlnet_flow
  std::unique_ptr<model::Denoiser> flow_guide;      // denoiser_flow_guide: autoguidance's weaker flow backbone
  std::unique_ptr<model::PhaseExtractor> extractor;
  DDPMSchedule schedule;
  std::map<int, std::vector<int>> lcm_ts;
  int ddim_offset = 1;
  double flow_scale = 1000.0;
  int phase_channels = 0;
  bool with_offset = false;
  int manifold_width = 0;
};

struct ContextImpl {
  Model model;
  model::TextEncoder::Workspace te;
  model::Denoiser::Workspace den, guide;
  model::PhaseControlNet::Workspace cn;
  model::MotionVAE::Workspace vae;
  model::PhaseExtractor::Workspace pe;
  SamplerScratch ss;
  std::vector<Mat> res;
  Mat emb, zero, z, zin, control;
  Mat emb_pair, pred_pair;  // classifier-free guidance in one pass: [embedding; zeros], the two predictions
  Motion last;
  Motion next;  // a generation goes here first; it becomes `last` only when it succeeded
  bool has_last = false;
  int threads = 0;      // 0 = the OpenMP default
  ProgressFn progress;  // empty = none
  explicit ContextImpl(const Model& m) : model(m) {}
};

// Sets the calling thread's OpenMP thread count to a context's setting for one call (0: unchanged) and
// restores it afterwards, also when the call throws.
class ThreadScope {
 public:
  explicit ThreadScope(int n) : prev_(omp_get_max_threads()), set_(n > 0) {
    if (set_) omp_set_num_threads(n);
  }
  ~ThreadScope() {
    if (set_) omp_set_num_threads(prev_);
  }
  ThreadScope(const ThreadScope&) = delete;
  ThreadScope& operator=(const ThreadScope&) = delete;

 private:
  int prev_;
  bool set_;
};

}  // namespace detail

using detail::ModelImpl;

// ---- Model ------------------------------------------------------------------------------------------------

Model Model::load(const std::string& dir_in) {
  auto m = std::make_shared<ModelImpl>();
  std::string dir = dir_in;
  while (dir.size() > 1 && dir.back() == '/') dir.pop_back();
  m->dir = dir;
  const std::string where = "model '" + dir + "'";
  const std::string json_path = dir + "/model.json";
  {
    std::error_code ec;  // a probe that opens nothing (a FIFO would block an open)
    BPC_CHECK(std::filesystem::exists(json_path, ec), where,
              ": no model.json (not an exported bpc model directory, or it does not exist)");
  }
  const Config meta = Config::load(json_path);
  const std::int64_t version = meta.at_int("format_version");  // compared whole: 2^40 + 1 is not 1
  BPC_CHECK(version >= kMinModelFormatVersion && version <= kModelFormatVersion, where, ": model.json format_version ",
            version, " is not supported (this library reads versions ", kMinModelFormatVersion, " to ",
            kModelFormatVersion, ")");
  m->format_version = static_cast<int>(version);
  m->name = meta.string_or("name", "");
  const std::string uncond = meta.string_or("unconditional_text", "zeros");
  BPC_CHECK(uncond == "zeros", where, ": unconditional_text '", uncond, "' is not supported (only \"zeros\")");

  // Checked reading of a listed file: existence and SHA-256.
  auto checked = [&](const std::string& what, const Config& entry) -> std::pair<std::string, std::string> {
    const std::string path = detail::model_file_path(dir, entry.at_string("file"), where + ": " + what);
    const std::string bytes = read_regular_file(path, kMaxNpzFileBytes, where + ": " + what);
    const std::string want = entry.at_string("sha256"), got = detail::sha256_hex(bytes);
    BPC_CHECK(got == want, where, ": ", what, ": checksum mismatch for '", path, "': SHA-256 ", got,
              ", model.json says ", want, " (the file is corrupt or was modified)");
    return {path, bytes};
  };

  // Skeleton, motion statistics.
  m->skeleton = skel::Skeleton::load(
      detail::model_file_path(dir, meta.string_or("skeleton", "skeleton.json"), where + ": skeleton"));
  {
    auto [path, bytes] = checked("motion_stats", meta.sub("motion_stats"));
    const NpzFile st = NpzFile::from_buffer(bytes.data(), bytes.size(), path);
    const int D = m->skeleton.feature_dim();
    for (const char* k : {"mean", "std"}) {
      BPC_CHECK(st.has(k), where, ": '", path, "' has no array '", k, "'");
      const NpyArray& a = st.at(k);
      BPC_CHECK(a.numel() == D, where, ": '", path, "': ", k, " has shape ", shape_str(a.shape), ", the skeleton has ",
                D, " features");
    }
    m->mean = st.at("mean").tensor().mat();
    m->std_ = st.at("std").tensor().mat();
    BPC_CHECK(m->mean.allFinite() && m->std_.allFinite() && (m->std_.array() > 0).all(), where, ": '", path,
              "': mean / std must be finite and std positive");
  }

  // Schedule and sampling defaults.
  const Config sch = meta.sub("schedule");
  m->schedule = DDPMSchedule(sch.int_in_or("num_train_steps", 1000, 2, 100000), sch.float_or("beta_start", 0.00085),
                             sch.float_or("beta_end", 0.012));
  const std::string bs = sch.string_or("beta_schedule", "scaled_linear");
  BPC_CHECK(bs == "scaled_linear", where, ": schedule.beta_schedule '", bs, "' is not supported (scaled_linear)");
  BPC_CHECK(sch.float_or("lcm_sigma_data", 0.5) == 0.5 && sch.float_or("lcm_timestep_scaling", 10.0) == 10.0, where,
            ": schedule.lcm_sigma_data / lcm_timestep_scaling other than 0.5 / 10 are not supported");
  m->ddim_offset = sch.int_in_or("ddim_steps_offset", 1, 0, m->schedule.num_train_steps() - 1);
  m->flow_scale = sch.float_or("flow_time_scale", 1000.0);
  if (sch.has("lcm_timesteps")) {
    const Config lt = sch.sub("lcm_timesteps");
    for (auto it = lt.json().begin(); it != lt.json().end(); ++it) {
      int steps = 0;
      try {
        steps = std::stoi(it.key());
      } catch (...) {
        fail(where, ": schedule.lcm_timesteps: key '", it.key(), "' is not a step count");
      }
      BPC_CHECK(steps >= 1 && steps <= m->schedule.num_train_steps(), where, ": schedule.lcm_timesteps: key '", it.key(),
                "' is not a step count in [1, num_train_steps]");
      std::vector<int> ts;
      for (auto v : lt.at_ints(it.key())) {
        BPC_CHECK(v >= 0 && v < m->schedule.num_train_steps(), where, ": schedule.lcm_timesteps.", it.key(),
                  ": timestep ", v, " is outside [0, num_train_steps)");
        ts.push_back(static_cast<int>(v));
      }
      BPC_CHECK(static_cast<int>(ts.size()) == steps, where, ": schedule.lcm_timesteps.", it.key(), " has ",
                ts.size(), " timesteps");
      m->lcm_ts[steps] = ts;
    }
  } else {
    for (int s : {1, 2, 4}) m->lcm_ts[s] = lcm_timesteps(s);
  }
  if (meta.has("sampling")) {
    const Config s = meta.sub("sampling");
    auto& d = m->defaults;
    d.lcm_steps = s.int_in_or("lcm_steps", d.lcm_steps, 1, 100000);
    d.ddim_steps = s.int_in_or("ddim_steps", d.ddim_steps, 1, 100000);
    d.flow_steps = s.int_in_or("flow_steps", d.flow_steps, 1, 100000);
    d.lcm_guidance = s.float_or("lcm_guidance", d.lcm_guidance);
    d.ddim_guidance = s.float_or("ddim_guidance", d.ddim_guidance);
    d.flow_guidance = s.float_or("flow_guidance", d.flow_guidance);
    d.control_strength = s.float_or("control_strength", d.control_strength);
    d.flow_late_guidance = s.float_or("flow_late_guidance", d.flow_late_guidance);
    d.flow_late_t = s.float_or("flow_late_t", d.flow_late_t);
    BPC_CHECK(d.flow_late_t >= 0.0 && d.flow_late_t <= 1.0, where, ": model.json sampling.flow_late_t must be in [0, 1], got ",
              d.flow_late_t);
    BPC_CHECK(std::isfinite(d.flow_late_guidance) && std::abs(d.flow_late_guidance) <= std::numeric_limits<float>::max(),
              where, ": model.json sampling.flow_late_guidance must be finite, got ", d.flow_late_guidance);
    d.flow_inpaint_ramp = s.int_in_or("flow_inpaint_ramp", d.flow_inpaint_ramp, 0, kMaxInpaintRamp);
    d.flow_autoguidance = s.float_or("flow_autoguidance", d.flow_autoguidance);
    BPC_CHECK(std::isfinite(d.flow_autoguidance) && d.flow_autoguidance >= 0.0 &&
                  d.flow_autoguidance <= std::numeric_limits<float>::max(),
              where, ": model.json sampling.flow_autoguidance must be finite and >= 0, got ", d.flow_autoguidance);
  }
  BPC_CHECK(meta.has("vocabulary"), where, ": model.json has no 'vocabulary' (the text encoder's word list)");
  try {
    m->vocab = model::Vocabulary::from_json(meta.json().at("vocabulary"));
  } catch (const Error& e) {
    fail(where, ": model.json: ", e.what());
  }

  // The word map (optional): words outside the vocabulary -> vocabulary words (tools/bpc_ref/wordmap.py).
  {
    const std::string wm_path = dir + "/word_map.json";
    std::error_code ec;
    if (std::filesystem::exists(wm_path, ec)) {
      const std::string what = where + ": word map '" + wm_path + "'";
      const Config wm = Config::load(detail::model_file_path(dir, "word_map.json", what));
      BPC_CHECK(wm.string_or("format", "") == "bpc-word-map", what, ": \"format\" is not \"bpc-word-map\"");
      const std::int64_t wv = wm.at_int("format_version");
      BPC_CHECK(wv == 1, what, ": format_version ", wv, " is not supported (this library reads 1)");
      BPC_CHECK(wm.has("map") && wm.json().at("map").is_object(), what, ": no \"map\" object");
      std::unordered_map<std::string, std::string> map;
      for (auto it = wm.json().at("map").begin(); it != wm.json().at("map").end(); ++it) {
        BPC_CHECK(it.value().is_string(), what, ": entry '", it.key(), "' is not a string");
        map.emplace(it.key(), it.value().get<std::string>());
      }
      try {
        m->vocab.set_word_map(std::move(map));
      } catch (const Error& e) {
        fail(what, ": ", e.what(), " (regenerate it for this vocabulary: python3 -m bpc_ref.wordmap MODEL_DIR)");
      }
    }
  }

  // Components.
  const Config comps = meta.sub("components");
  bool have_vae = false, have_text = false;
  for (auto it = comps.json().begin(); it != comps.json().end(); ++it) {
    const std::string name = it.key();
    const Config entry = comps.sub(name);
    auto [path, bytes] = checked("component '" + name + "'", entry);
    NpzFile npz = NpzFile::from_buffer(bytes.data(), bytes.size(), path);
    for (const auto& kv : npz.arrays())  // caught here, not as a NaN motion at generate time
      BPC_CHECK(kv.second.all_finite(), where, ": component '", name, "': '", path, "': tensor '", kv.first,
                "' contains NaN or infinity");
    ComponentInfo info;
    info.name = name;
    info.file = entry.at_string("file");
    info.sha256 = entry.at_string("sha256");
    info.bytes = static_cast<std::int64_t>(bytes.size());
    info.tensors = static_cast<std::int64_t>(npz.arrays().size());
    for (const auto& kv : npz.arrays()) info.parameters += kv.second.numel();
    const Config cfg = entry.sub("config");
    info.config_json = cfg.json().dump();
    info.used = true;
    try {
      WeightMap w(std::move(npz));
      if (name == "vae") {
        m->vae = model::MotionVAE(cfg, w);
        have_vae = true;
      } else if (name == "text_encoder") {
        m->text = model::TextEncoder(cfg, w);
        have_text = true;
      } else if (name == "denoiser_ddpm" || name == "denoiser_lcm" || name == "denoiser_flow") {
        const int k = name == "denoiser_ddpm" ? 0 : name == "denoiser_lcm" ? 1 : 2;
        m->den[k] = std::make_unique<model::Denoiser>(cfg, w);
      } else if (name == "denoiser_flow_guide") {
        m->flow_guide = std::make_unique<model::Denoiser>(cfg, w);
      } else if (name == "controlnet_lcm" || name == "controlnet_flow") {
        m->cn[name == "controlnet_lcm" ? 1 : 2] = std::make_unique<model::PhaseControlNet>(cfg, w);
      } else if (name == "phase_extractor") {
        m->extractor = std::make_unique<model::PhaseExtractor>(cfg, w);
      } else {
        info.used = false;  // unknown component: listed by inspect, not built
      }
      if (info.used) w.finish();
    } catch (const Error& e) {
      fail(where, ": component '", name, "': ", e.what());
    }
    m->comps.push_back(std::move(info));
  }
  BPC_CHECK(have_vae, where, ": model.json lists no 'vae' component");
  BPC_CHECK(have_text, where, ": model.json lists no 'text_encoder' component");
  BPC_CHECK(m->den[0] || m->den[1] || m->den[2], where, ": model.json lists no denoiser (denoiser_lcm, denoiser_ddpm or denoiser_flow)");

  // Consistency between components.
  const auto& vc = m->vae.config();
  BPC_CHECK(vc.nfeats == m->skeleton.feature_dim(), where, ": the VAE takes ", vc.nfeats, " features, the skeleton has ",
            m->skeleton.feature_dim());
  BPC_CHECK(m->vocab.size() == m->text.config().vocab_size, where, ": vocabulary has ", m->vocab.size(),
            " words, text_encoder.vocab_size is ", m->text.config().vocab_size);
  const char* dnames[3] = {"denoiser_ddpm", "denoiser_lcm", "denoiser_flow"};
  for (int k = 0; k < 3; ++k) {
    if (!m->den[k]) continue;
    const auto& dc = m->den[k]->config();
    BPC_CHECK(dc.n_latent == vc.n_latent && dc.latent_dim == vc.latent_dim, where, ": ", dnames[k], " latent [",
              dc.n_latent, ", ", dc.latent_dim, "] differs from the VAE's [", vc.n_latent, ", ", vc.latent_dim, "]");
    BPC_CHECK(dc.text_dim == m->text.config().text_dim, where, ": ", dnames[k], " takes text_dim ", dc.text_dim,
              ", the text encoder gives ", m->text.config().text_dim);
    BPC_CHECK((k == 1) == (dc.guidance_dim > 0), where, ": ", dnames[k],
              k == 1 ? " must embed the guidance scale (guidance_dim > 0)" : " must not embed the guidance scale");
  }
  if (m->flow_guide) {  // autoguidance: the guide predicts the same velocity as the flow backbone, from the same inputs
    const auto& gc = m->flow_guide->config();
    BPC_CHECK(m->den[2], where, ": denoiser_flow_guide without the flow backbone denoiser_flow");
    BPC_CHECK(gc.n_latent == vc.n_latent && gc.latent_dim == vc.latent_dim, where, ": denoiser_flow_guide latent [",
              gc.n_latent, ", ", gc.latent_dim, "] differs from the VAE's [", vc.n_latent, ", ", vc.latent_dim, "]");
    BPC_CHECK(gc.text_dim == m->text.config().text_dim, where, ": denoiser_flow_guide takes text_dim ", gc.text_dim,
              ", the text encoder gives ", m->text.config().text_dim);
    BPC_CHECK(gc.guidance_dim == 0, where, ": denoiser_flow_guide must not embed the guidance scale");
  }
  BPC_CHECK(m->defaults.flow_autoguidance == 0.0 || m->flow_guide, where, ": model.json sampling.flow_autoguidance is ",
            m->defaults.flow_autoguidance, " but the model has no guide backbone (component denoiser_flow_guide)");
  const int P = static_cast<int>(model::phase_parts().size());
  if (m->extractor) {
    m->phase_channels = m->extractor->channels();
    m->with_offset = m->extractor->with_offset();
    BPC_CHECK(m->extractor->config().part_features.size() == static_cast<size_t>(P), where,
              ": phase_extractor has the wrong number of body parts");
    for (const auto& idx : m->extractor->config().part_features)
      for (auto i : idx)
        BPC_CHECK(i < vc.nfeats, where, ": phase_extractor uses feature ", i, ", the model has ", vc.nfeats);
  }
  for (int k = 1; k < 3; ++k) {
    if (!m->cn[k]) continue;
    const char* cname = k == 1 ? "controlnet_lcm" : "controlnet_flow";
    BPC_CHECK(m->den[k], where, ": ", cname, " without its backbone ", dnames[k]);
    const auto& cc = m->cn[k]->config();
    const int pd = static_cast<int>(cc.phase_encoder.phase_dim);
    if (m->phase_channels == 0) {  // no extractor: the manifold width alone says K (assume no offsets)
      BPC_CHECK(pd % (2 * P) == 0, where, ": ", cname, " phase_dim ", pd, " is not a multiple of ", 2 * P);
      m->phase_channels = pd / (2 * P);
    }
    BPC_CHECK(pd == phase::manifold_width(P, m->phase_channels, m->with_offset), where, ": ", cname, " phase_dim ", pd,
              " differs from the phase manifold width ", phase::manifold_width(P, m->phase_channels, m->with_offset));
    BPC_CHECK(cc.denoiser.d_model == m->den[k]->config().d_model && cc.denoiser.n_layers == m->den[k]->config().n_layers,
              where, ": ", cname, " does not mirror ", dnames[k], " (d_model / n_layers differ)");
    BPC_CHECK((k == 1) == (cc.denoiser.guidance_dim > 0), where, ": ", cname, " guidance_dim does not match its backbone");
    BPC_CHECK(cc.phase_encoder.frames_per_token == vc.frames_per_token, where, ": ", cname,
              " phase_encoder.frames_per_token ", cc.phase_encoder.frames_per_token, " differs from the VAE's ",
              vc.frames_per_token, " (its control embedding must have the latent's token count)");
  }
  m->manifold_width = m->phase_channels ? phase::manifold_width(P, m->phase_channels, m->with_offset) : 0;

  Model out;
  out.impl_ = std::move(m);
  return out;
}

const std::string& Model::dir() const { return impl_->dir; }
const std::string& Model::name() const { return impl_->name; }
int Model::format_version() const { return impl_->format_version; }
const std::vector<ComponentInfo>& Model::components() const { return impl_->comps; }
const SamplingDefaults& Model::defaults() const { return impl_->defaults; }
int Model::max_frames() const { return static_cast<int>(impl_->vae.config().max_frames); }
int Model::n_features() const { return static_cast<int>(impl_->vae.config().nfeats); }
int Model::n_joints() const { return impl_->skeleton.n_joints(); }
int Model::text_dim() const { return static_cast<int>(impl_->text.config().text_dim); }
int Model::max_words() const { return static_cast<int>(impl_->text.config().max_words); }
int Model::n_latent() const { return static_cast<int>(impl_->vae.config().n_latent); }
int Model::latent_dim() const { return static_cast<int>(impl_->vae.config().latent_dim); }
int Model::frames_per_token() const { return static_cast<int>(impl_->vae.config().frames_per_token); }
int Model::latent_tokens(int n_frames) const {
  BPC_CHECK(n_frames >= 1 && n_frames <= max_frames(), "n_frames ", n_frames, " is outside [1, ", max_frames(),
            "] (the model's max_frames)");
  return static_cast<int>(impl_->vae.tokens_for(n_frames));
}
double Model::fps() const { return impl_->skeleton.fps; }
bool Model::has_sampler(SamplerKind k) const { return impl_->den[detail::kind_index(k)] != nullptr; }
bool Model::has_control(SamplerKind k) const { return impl_->cn[detail::kind_index(k)] != nullptr; }
bool Model::has_phase_extractor() const { return impl_->extractor != nullptr; }
int Model::phase_parts() const { return static_cast<int>(model::phase_parts().size()); }
int Model::phase_channels() const { return impl_->phase_channels; }
bool Model::phase_with_offset() const { return impl_->with_offset; }
int Model::manifold_width() const { return impl_->manifold_width; }
const skel::Skeleton& Model::skeleton() const { return impl_->skeleton; }
const phase::BodyParts& Model::body_parts() const { return phase::BodyParts::standard(); }
const RowVec& Model::feature_mean() const { return impl_->mean; }
const RowVec& Model::feature_std() const { return impl_->std_; }

std::vector<int> Model::lcm_step_counts() const {
  std::vector<int> out;
  for (const auto& kv : impl_->lcm_ts) out.push_back(kv.first);
  return out;
}
int Model::train_steps() const { return impl_->schedule.num_train_steps(); }

int Model::steps_for(const GenerateParams& p) const {
  if (p.steps != 0) return p.steps;
  const auto& d = impl_->defaults;
  return p.sampler == SamplerKind::LCM ? d.lcm_steps : p.sampler == SamplerKind::DDIM ? d.ddim_steps : d.flow_steps;
}
LateGuidance Model::late_guidance_for(const GenerateParams& p) const {
  if (p.sampler != SamplerKind::Flow) return {};
  const auto& d = impl_->defaults;
  return {p.late_guidance ? *p.late_guidance : d.flow_late_guidance, p.late_guidance_t ? *p.late_guidance_t : d.flow_late_t};
}
int Model::inpaint_ramp_for(const GenerateParams& p) const {
  if (p.inpaint_ramp) return *p.inpaint_ramp;
  return p.sampler == SamplerKind::Flow ? impl_->defaults.flow_inpaint_ramp : 0;
}
double Model::autoguidance_for(const GenerateParams& p) const {
  if (p.sampler != SamplerKind::Flow) return 0.0;
  return p.autoguidance ? *p.autoguidance : impl_->defaults.flow_autoguidance;
}
bool Model::has_flow_guide() const { return impl_->flow_guide != nullptr; }
double Model::guidance_for(const GenerateParams& p) const {
  if (p.guidance) return *p.guidance;
  const auto& d = impl_->defaults;
  return p.sampler == SamplerKind::LCM ? d.lcm_guidance : p.sampler == SamplerKind::DDIM ? d.ddim_guidance
                                                                                          : d.flow_guidance;
}

Mat Model::normalise(const MatRef& f) const {
  BPC_CHECK(f.cols() == n_features(), "normalise: features have ", f.cols(), " columns, the model ", n_features());
  Mat out = f;
  out.array().rowwise() -= impl_->mean.array();
  out.array().rowwise() /= impl_->std_.array();
  return out;
}
Mat Model::denormalise(const MatRef& f) const {
  BPC_CHECK(f.cols() == n_features(), "denormalise: features have ", f.cols(), " columns, the model ", n_features());
  Mat out = f;
  out.array().rowwise() *= impl_->std_.array();
  out.array().rowwise() += impl_->mean.array();
  return out;
}

Mat Model::load_bvh_features(const std::string& path) const {
  return skel::bvh_to_control_features(path, impl_->skeleton);
}

phase::PhaseParams Model::edit_params(const phase::PhaseParams& params,
                                      const std::vector<phase::PhaseEdit>& edits) const {
  BPC_CHECK(impl_->phase_channels > 0, "phase edits: the model has no phase model (no phase_extractor, no controlnet)");
  params.validate();
  BPC_CHECK(params.n_parts == phase_parts() && params.n_channels == phase_channels(), "phase edits: the parameters have ",
            params.n_parts, " parts x ", params.n_channels, " channels, the model ", phase_parts(), " x ",
            phase_channels());
  BPC_CHECK(params.A.allFinite() && params.F.allFinite() && params.S.allFinite() && params.B.allFinite(),
            "phase edits: the phase parameters contain NaN or infinity");
  return phase::apply_edits(params, edits, impl_->with_offset, body_parts());
}
phase::PhaseParams Model::edit_params(const phase::PhaseParams& params, const std::vector<std::string>& edits) const {
  return edit_params(params, phase::parse_edits(edits, body_parts()));
}
Mat Model::manifold(const phase::PhaseParams& params) const {
  BPC_CHECK(impl_->phase_channels > 0, "phase manifold: the model has no phase model");
  params.validate();
  BPC_CHECK(params.n_parts == phase_parts() && params.n_channels == phase_channels(), "phase manifold: the parameters have ",
            params.n_parts, " parts x ", params.n_channels, " channels, the model ", phase_parts(), " x ",
            phase_channels());
  return phase::manifold(params, impl_->with_offset);
}
Mat Model::apply_edits(const phase::PhaseParams& params, const std::vector<std::string>& edits) const {
  return manifold(edit_params(params, edits));
}
Mat Model::apply_edits(const phase::PhaseParams& params, const std::vector<phase::PhaseEdit>& edits) const {
  return manifold(edit_params(params, edits));
}

namespace {
/// The skeleton motion of a generated motion: features_to_motion, then the foot lock when the motion asks for
/// it. The one place that turns features into what a user sees (positions, BVH, JSON).
skel::Motion skeleton_motion(const Motion& m, const skel::Skeleton& s) {
  skel::Motion sm = skel::features_to_motion(m.features, s);
  if (m.foot_lock) skel::foot_lock(sm, s, skel::foot_contacts(m.features, s));
  return sm;
}
}  // namespace

void Model::kinematics(Motion& m) const {
  const auto& s = impl_->skeleton;
  BPC_CHECK(m.features.cols() == n_features(), "kinematics: features have ", m.features.cols(), " columns, the model ",
            n_features());
  const int T = static_cast<int>(m.features.rows()), J = s.n_joints();
  const skel::Motion sm = skeleton_motion(m, s);
  const auto& pos = sm.positions;
  const auto& rot = sm.rotations;
  m.positions.resize(T, J * 3);
  m.rotations.resize(T, J * 4);
  for (int t = 0; t < T; ++t)
    for (int j = 0; j < J; ++j) {
      const auto& p = pos[static_cast<size_t>(t * J + j)];
      for (int c = 0; c < 3; ++c) m.positions(t, j * 3 + c) = static_cast<float>(p[c]);
      const glm::dquat q = skel::mat_to_quat(rot[static_cast<size_t>(t * J + j)]);
      m.rotations(t, j * 4 + 0) = static_cast<float>(q.w);
      m.rotations(t, j * 4 + 1) = static_cast<float>(q.x);
      m.rotations(t, j * 4 + 2) = static_cast<float>(q.y);
      m.rotations(t, j * 4 + 3) = static_cast<float>(q.z);
    }
}

std::vector<std::string> Model::unknown_words(const std::string& text) const {
  return impl_->vocab.encode(text, max_words()).unknown;
}

namespace {
TextReading reading_of(model::Vocabulary::Encoded&& e) {
  TextReading r;
  r.words = std::move(e.read);
  r.mapped = std::move(e.mapped);
  r.unknown = std::move(e.unknown);
  r.known = static_cast<int>(e.known());
  return r;
}
}  // namespace

std::vector<std::string> split_then(const std::string& text) {
  std::vector<std::string> parts;
  std::vector<std::string> cur;
  auto flush = [&] {
    if (!cur.empty() && cur.back() == "and") cur.pop_back();
    std::string part;
    for (const auto& w : cur) part += (part.empty() ? "" : " ") + w;
    if (!part.empty()) parts.push_back(part);
    cur.clear();
  };
  for (const auto& w : model::tokenize(text)) {
    if (w == "then") {
      flush();
    } else {
      cur.push_back(w);
    }
  }
  flush();
  return parts;
}

std::string TextReading::text() const {
  std::string out;
  for (const auto& w : words) out += (out.empty() ? "" : " ") + w;
  return out;
}
TextReading Model::read_text(const std::string& text) const {
  check_text(text, "text");
  return reading_of(impl_->vocab.encode(text, max_words()));
}
const std::vector<std::string>& Model::vocabulary() const { return impl_->vocab.words(); }
int Model::word_map_size() const { return static_cast<int>(impl_->vocab.word_map().size()); }

std::string Model::to_bvh(const Motion& m) const { return to_bvh(m, false); }
std::string Model::to_bvh(const Motion& m, bool metres) const {
  BPC_CHECK(m.features.rows() >= 1, "BVH output: empty motion");
  skel::BvhWriteOptions opt;
  opt.metres = metres;
  return skel::motion_to_bvh(skeleton_motion(m, impl_->skeleton), impl_->skeleton, opt);
}
std::string Model::to_gltf(const Motion& m, bool binary) const {
  BPC_CHECK(m.features.rows() >= 1, "glTF output: empty motion");
  skel::GltfWriteOptions opt;
  opt.binary = binary;
  opt.generator = std::string("bpc ") + version();
  return skel::motion_to_gltf(skeleton_motion(m, impl_->skeleton), impl_->skeleton, opt);
}
std::string Model::to_json(const Motion& m, int indent) const {
  BPC_CHECK(m.features.rows() >= 1, "JSON output: empty motion");
  return skel::motion_to_json_string(skeleton_motion(m, impl_->skeleton), impl_->skeleton, indent);
}
void Model::write_bvh(const std::string& path, const Motion& m) const { write_bvh(path, m, false); }
void Model::write_bvh(const std::string& path, const Motion& m, bool metres) const {
  write_file_atomic(path, to_bvh(m, metres), "BVH output");
}
void Model::write_gltf(const std::string& path, const Motion& m) const {
  const skel::GltfFile kind = skel::gltf_file_kind(path);
  BPC_CHECK(kind != skel::GltfFile::None, "glTF output: '", path, "' must end in .gltf or .glb");
  write_file_atomic(path, to_gltf(m, kind == skel::GltfFile::Glb), "glTF output");
}
void Model::write_json(const std::string& path, const Motion& m, int indent) const {
  write_file_atomic(path, to_json(m, indent), "JSON output");
}

bool Model::windowed(const GenerateParams& p) const {
  return !p.timeline.empty() || p.prefix.size() != 0 || p.n_frames > max_frames();
}

namespace {
int round_to(int x, int q) { return (x + q / 2) / q * q; }

// The windows of a windowed generation; every check of its parameters (the caller has checked the rest).
std::vector<WindowPlan> plan_windows_checked(const Model& model, const GenerateParams& p) {
  const int G = model.frames_per_token(), mf = model.max_frames(), n = p.n_frames;
  if (G <= 0) {
    BPC_CHECK(p.prefix.size() == 0, "a prefix needs a model with a time-invariant latent (vae frames_per_token > 0); "
              "model '", model.dir(), "' has none");
    BPC_CHECK(p.timeline.empty(), "a timeline needs a model with a time-invariant latent (vae frames_per_token > 0); "
              "model '", model.dir(), "' has none");
    fail("n_frames ", n, " is outside [1, ", mf, "] (the model's max_frames; longer motions need a model with a "
         "time-invariant latent, vae frames_per_token > 0)");
  }
  BPC_CHECK(n >= 1 && n <= kMaxLongFrames, "n_frames ", n, " is outside [1, ", kMaxLongFrames, "] (up to the model's max_frames ",
            mf, " in one window, beyond that window by window)");
  const int W = mf / G * G;  // a window: whole tokens
  BPC_CHECK(W >= 4 * G, "windowed generation needs windows of at least 4 latent tokens; the model's max_frames ", mf,
            " holds ", W / G);
  BPC_CHECK(p.overlap_frames >= 0 && p.overlap_frames <= kMaxLongFrames, "overlap_frames ", p.overlap_frames,
            " is outside [0, ", W / 2, "] (0 = the default)");
  BPC_CHECK(p.transition_frames >= 0 && p.transition_frames <= kMaxLongFrames, "transition_frames ",
            p.transition_frames, " is outside [0, ", W / 2, "] (0 = the default)");
  // Defaults: kDefaultOverlapFrames as whole tokens, at most half a window (a model with short windows).
  const int half_tokens = W / G / 2, default_tokens = std::max(1, kDefaultOverlapFrames / G);
  const int O = p.overlap_frames == 0 ? std::min(default_tokens, half_tokens) * G
                                      : std::max(G, round_to(p.overlap_frames, G));
  const int TR = p.transition_frames == 0
                     ? std::max(2, std::min(default_tokens / 2 * 2, half_tokens / 2 * 2)) * G
                     : std::max(2 * G, round_to(p.transition_frames, 2 * G));
  BPC_CHECK(O <= W / 2, "overlap_frames ", p.overlap_frames, " is more than half a window (", W / 2, " frames; ",
            G, " frames per latent token)");
  BPC_CHECK(TR <= W / 2, "transition_frames ", p.transition_frames, " is more than half a window (", W / 2, " frames)");
  BPC_CHECK(p.initial_noise.size() == 0, "initial_noise is for single-window generations (n_frames <= ", mf,
            ", no timeline); a windowed generation draws each window's noise from the seed");
  // A prefix: the motion before the first generated window.
  const int P = static_cast<int>(p.prefix.rows()), Pt = P / G * G;
  if (p.prefix.size() != 0) {
    BPC_CHECK(p.prefix.cols() == model.n_features(), "prefix has ", p.prefix.cols(), " feature columns, the model has ",
              model.n_features());
    BPC_CHECK(P >= G, "prefix has ", P, " frames; at least one latent token (", G, " frames) is needed");
    BPC_CHECK(P < n, "prefix has ", P, " frames; n_frames ", n, " (which counts them) must be larger");
    BPC_CHECK(p.prefix.allFinite(), "prefix contains NaN or infinity");
  }
  // Segment starts, rounded to tokens.
  std::vector<int> a;
  if (p.timeline.empty()) {
    a.push_back(0);
  } else {
    BPC_CHECK(p.text.empty() && p.embedding.size() == 0,
              "give either a text (or embedding) or a timeline, not both");
    const double fps = model.fps();
    for (size_t i = 0; i < p.timeline.size(); ++i) {
      const TimelineSegment& seg = p.timeline[i];
      const std::string where = "timeline segment " + std::to_string(i) + " (frame " + std::to_string(seg.start_frame) + ")";
      BPC_CHECK(seg.start_frame >= 0 && seg.start_frame < n, where, ": start frame ", seg.start_frame,
                " is outside the motion [0, ", n, ")");
      BPC_CHECK(i > 0 || seg.start_frame == 0, where, ": the first segment must start at frame 0");
      BPC_CHECK(i == 0 || seg.start_frame > p.timeline[i - 1].start_frame, where, ": starts before or with segment ",
                i - 1, " (frame ", p.timeline[i - 1].start_frame, "); starts must increase");
      if (seg.embedding.size() != 0) {
        BPC_CHECK(seg.embedding.size() == model.text_dim(), where, ": text embedding has ", seg.embedding.size(),
                  " values, the model takes ", model.text_dim());
        BPC_CHECK(seg.embedding.allFinite(), where, ": text embedding contains NaN or infinity");
      } else {
        BPC_CHECK(!seg.text.empty(), where, ": empty text");
        try {
          check_text(seg.text, "text");
          model::TextEncoder::check_known(model.impl().vocab.encode(seg.text, model.max_words()), seg.text);
        } catch (const Error& e) {
          fail(where, ": ", e.what());
        }
      }
      a.push_back(round_to(seg.start_frame, G));
    }
    // With a prefix, segment 0 continues it; the first transition must start after the prefix's last frame, or
    // it would cross-fade the prefix into the second text (the frames count the prefix: 0 is its first frame).
    if (P > 0 && a.size() > 1)
      BPC_CHECK(a[1] - TR / 2 >= P, "timeline segment 1 (frame ", p.timeline[1].start_frame, ") starts its transition at frame ",
                a[1] - TR / 2, " (starts rounded to ", G, "-frame tokens; transitions of ", TR,
                " frames centred on the start), inside the prefix (", P, " frames); start it at frame ", P + TR / 2,
                " or later (the timeline's frames count the prefix)");
    for (size_t i = 1; i < a.size(); ++i) {
      const int end = i + 1 < a.size() ? a[i + 1] : n;
      const int len_prev = a[i] - a[i - 1];
      BPC_CHECK(len_prev >= TR, "timeline segment ", i - 1, " (frame ", p.timeline[i - 1].start_frame, ") is ", len_prev,
                " frames long (starts rounded to ", G, "-frame tokens), shorter than the transition (", TR, " frames, ",
                TR / fps, " s)");
      BPC_CHECK(end - a[i] >= TR, "timeline segment ", i, " (frame ", p.timeline[i].start_frame, ") is ", end - a[i],
                " frames long (to ", i + 1 < a.size() ? "the next segment" : "the end of the motion", "), shorter than the transition (",
                TR, " frames, ", TR / fps, " s)");
    }
  }
  // Windows: segment i covers [a_i - TR/2, a_{i+1} + TR/2) (the motion's ends without the half transitions).
  std::vector<WindowPlan> plan;
  const int h = TR / 2;
  for (size_t i = 0; i < a.size(); ++i) {
    const int r0 = i > 0 ? a[i] - h : P > 0 ? Pt - std::min(O, Pt) : 0, r1 = i + 1 == a.size() ? n : a[i + 1] + h;
    int s = r0;
    for (bool first = true;; first = false) {
      WindowPlan w;
      w.start = s;
      w.frames = std::min(W, r1 - s);
      w.segment = static_cast<int>(i);
      if (!first) {
        w.overlap = w.inpainted = O;
      } else if (i == 0 && P > 0) {  // continues the prefix: every frame of it the window covers is cross-faded
        w.overlap = P - s;
        w.inpainted = Pt - s;
      } else if (i > 0) {
        w.overlap = TR;
        w.inpainted = h / G * G;  // the previous text's half of the transition
      }
      plan.push_back(w);
      if (s + w.frames >= r1) break;
      s += w.frames - O;
    }
  }
  return plan;
}
}  // namespace

std::vector<WindowPlan> Model::plan_windows(const GenerateParams& p) const {
  validate(p);
  BPC_CHECK(windowed(p), "plan_windows: ", p.n_frames, " frames without a timeline are one window (n_frames <= ",
            max_frames(), ")");
  return plan_windows_checked(*this, p);
}

void Model::validate(const GenerateParams& p) const {
  const ModelImpl& m = *impl_;
  const char* sname = sampler_kind_name(p.sampler);
  const bool win = windowed(p);
  if (win) {
    plan_windows_checked(*this, p);
  } else if (frames_per_token() > 0) {
    BPC_CHECK(p.n_frames >= 1 && p.n_frames <= max_frames(), "n_frames ", p.n_frames, " is outside [1, ",
              kMaxLongFrames, "] (up to the model's max_frames ", max_frames(), " in one window, beyond that window by window)");
  } else {
    BPC_CHECK(p.n_frames >= 1 && p.n_frames <= max_frames(), "n_frames ", p.n_frames, " is outside [1, ", max_frames(),
              "] (the model's max_frames)");
  }
  if (!has_sampler(p.sampler)) {
    std::string have;
    for (SamplerKind k : {SamplerKind::LCM, SamplerKind::DDIM, SamplerKind::Flow})
      if (has_sampler(k)) have += (have.empty() ? "" : ", ") + std::string(sampler_kind_name(k));
    fail("the model has no ", sname, " sampler (component ",
         p.sampler == SamplerKind::DDIM ? "denoiser_ddpm" : p.sampler == SamplerKind::LCM ? "denoiser_lcm" : "denoiser_flow",
         " is missing; it has: ", have, ")");
  }
  const int steps = steps_for(p);
  switch (p.sampler) {
    case SamplerKind::LCM:
      if (!m.lcm_ts.count(steps)) {
        std::string av;
        for (const auto& kv : m.lcm_ts) av += (av.empty() ? "" : ", ") + std::to_string(kv.first);
        fail("LCM: no timestep table for ", steps, " steps in the model (available: ", av, ")");
      }
      break;
    case SamplerKind::DDIM:
      BPC_CHECK(steps >= 1 && steps <= m.schedule.num_train_steps(), "DDIM: steps must be in [1, ",
                m.schedule.num_train_steps(), "], got ", steps);
      break;
    case SamplerKind::Flow:
      BPC_CHECK(steps >= 1 && steps <= kMaxFlowSteps, "flow: steps must be in [1, ", kMaxFlowSteps, "], got ", steps);
      break;
  }
  // The kernels compute in float: a guidance or strength beyond float's range would become infinity.
  const double fmax = std::numeric_limits<float>::max();
  BPC_CHECK(std::isfinite(guidance_for(p)) && std::abs(guidance_for(p)) <= fmax,
            "guidance must be finite (within float range), got ", guidance_for(p));
  if (p.late_guidance || p.late_guidance_t) {
    BPC_CHECK(p.sampler == SamplerKind::Flow, "late guidance is a flow sampler setting (sampler ",
              sampler_kind_name(p.sampler), ")");
    const LateGuidance late = late_guidance_for(p);
    BPC_CHECK(std::isfinite(late.guidance) && std::abs(late.guidance) <= fmax,
              "late guidance must be finite (within float range), got ", late.guidance);
    BPC_CHECK(late.until_t >= 0.0 && late.until_t <= 1.0, "late guidance: the flow time it starts at must be in [0, 1], got ",
              late.until_t);
  }
  if (p.autoguidance) {
    BPC_CHECK(p.sampler == SamplerKind::Flow, "autoguidance is a flow sampler setting (sampler ",
              sampler_kind_name(p.sampler), ")");
    BPC_CHECK(std::isfinite(*p.autoguidance) && *p.autoguidance >= 0.0 && *p.autoguidance <= fmax,
              "autoguidance must be finite and >= 0 (0 = off), got ", *p.autoguidance);
  }
  if (autoguidance_for(p) > 0.0) {
    BPC_CHECK(has_flow_guide(), "autoguidance ", autoguidance_for(p),
              ": the model has no guide backbone (component denoiser_flow_guide)");
    BPC_CHECK(!p.guidance && !p.late_guidance && !p.late_guidance_t, "autoguidance ", autoguidance_for(p),
              " replaces classifier-free guidance in the flow sampler: give autoguidance 0 to use guidance or late "
              "guidance");
  }
  if (p.inpaint_ramp)
    BPC_CHECK(*p.inpaint_ramp >= 0 && *p.inpaint_ramp <= kMaxInpaintRamp, "inpaint_ramp must be in [0, ",
              kMaxInpaintRamp, "] latent tokens, got ", *p.inpaint_ramp);
  if (!p.timeline.empty()) {
    // checked by plan_windows_checked
  } else if (p.embedding.size() != 0) {
    BPC_CHECK(p.embedding.size() == text_dim(), "text embedding has ", p.embedding.size(), " values, the model takes ",
              text_dim());
    BPC_CHECK(p.embedding.allFinite(), "text embedding contains NaN or infinity");
  } else {
    BPC_CHECK(!p.text.empty(), "no text and no text embedding given");
    check_text(p.text, "text");
    model::TextEncoder::check_known(m.vocab.encode(p.text, max_words()), p.text);
  }
  if (p.control.size() != 0) {
    BPC_CHECK(has_control(p.sampler), "the model has no Phase ControlNet for the ", sname, " sampler");
    BPC_CHECK(p.control.rows() == p.n_frames, "control phase has ", p.control.rows(), " frames, generating ", p.n_frames);
    BPC_CHECK(p.control.cols() == manifold_width(), "control phase has ", p.control.cols(),
              " columns, the model's phase manifold has ", manifold_width());
    BPC_CHECK(p.control.allFinite(), "control phase contains NaN or infinity");
  }
  const double strength = p.strength ? *p.strength : m.defaults.control_strength;
  BPC_CHECK(std::isfinite(strength) && std::abs(strength) <= fmax,
            "control strength must be finite (within float range), got ", strength);
  if (p.initial_noise.size() != 0 && !win) {
    const int n = latent_tokens(p.n_frames);
    BPC_CHECK(p.initial_noise.size() == n * latent_dim(), "initial noise has ", p.initial_noise.size(),
              " values, the latent of ", p.n_frames, " frames is [", n, ", ", latent_dim(), "]");
    BPC_CHECK(p.initial_noise.allFinite(), "initial noise contains NaN or infinity");
  }
}

// ---- Context ----------------------------------------------------------------------------------------------

Context::Context(const Model& model) : impl_(std::make_unique<detail::ContextImpl>(model)) {
  BPC_CHECK(model.impl_ != nullptr, "Context: the model is not loaded (use Model::load)");
}
Context::~Context() = default;
Context::Context(Context&&) noexcept = default;
Context& Context::operator=(Context&&) noexcept = default;

const Model& Context::model() const { return impl_->model; }
void Context::set_threads(int n) {
  BPC_CHECK(n >= 0, "set_threads: ", n, " threads (use 0 for the OpenMP default)");
  impl_->threads = n;
}
int Context::threads() const { return impl_->threads; }
void Context::set_progress(ProgressFn fn) { impl_->progress = std::move(fn); }
const Motion& Context::last() const { return impl_->last; }
bool Context::has_last() const { return impl_->has_last; }

Mat Context::embed(const std::string& text, TextReading* reading) {
  const ModelImpl& m = *impl_->model.impl_;
  check_text(text, "text");
  const detail::ThreadScope threads(impl_->threads);
  Mat emb;
  auto e = m.text.embed(m.vocab, text, emb, impl_->te);
  if (reading) *reading = reading_of(std::move(e));
  return emb;
}
Mat Context::embed(const std::string& text, std::vector<std::string>* unknown) {
  TextReading r;
  Mat emb = embed(text, &r);
  if (unknown) *unknown = std::move(r.unknown);
  return emb;
}

namespace detail {

// The latent tokens a window conditions on (latent inpainting): rows [0, n) of the window's latent are known
// (`known`, normalised latent); at each sampler call they are replaced by `known` noised to the call's level
// with the window's own initial noise `eps` (DDPM: sqrt(abar_t) x + sqrt(1 - abar_t) eps; flow:
// (1 - t) x + t eps), and after the last step row i becomes w_i known + (1 - w_i) (the sampler's own row),
// w_i = min(1, (n - i) / (ramp + 1)) (GenerateParams::inpaint_ramp; ramp 0: the known rows exactly).
struct Inpaint {
  int n = 0, ramp = 0;
  Mat known, eps;
};

// One sampler run on c.z (z_T in, the normalised latent out) with embedding `emb` and, when `cn`, the control
// embedding in c.control. `step` counts the conditional evaluations over the whole generation (progress),
// `total` is their number.
void run_sampler(ContextImpl& c, const GenerateParams& p, const Mat& emb, const model::PhaseControlNet* cn, Rng& rng,
                 const Inpaint* inp, int& step, int total) {
  const Model& model = c.model;
  const ModelImpl& m = model.impl();
  const int k = detail::kind_index(p.sampler);
  const model::Denoiser& den = *m.den[k];
  const double strength = p.strength ? *p.strength : m.defaults.control_strength;
  const double guidance = model.guidance_for(p);
  const int steps = model.steps_for(p);
  const bool flow = p.sampler == SamplerKind::Flow;
  const std::optional<double> w = p.sampler == SamplerKind::LCM ? std::optional<double>(guidance) : std::nullopt;
  auto report = [&](int done) {
    if (c.progress && !c.progress(done, total))
      throw Cancelled("generation cancelled by the progress callback at step " + std::to_string(done) + " of " +
                      std::to_string(total));
  };
  // The latent the networks see: z, with the inpainted tokens replaced by the known ones at t's noise level.
  auto network_input = [&](const Mat& z, double t) -> const Mat& {
    if (!inp || inp->n == 0) return z;
    double a, b;
    if (flow) {
      a = 1.0 - t, b = t;
    } else {
      const double ab = m.schedule.abar(static_cast<int>(std::lround(t)));
      a = std::sqrt(ab), b = std::sqrt(1.0 - ab);
    }
    c.zin = z;
    c.zin.topRows(inp->n) = static_cast<float>(a) * inp->known + static_cast<float>(b) * inp->eps;
    return c.zin;
  };
  // Backbone (+ ControlNet) on z with the text embedding rows `e`: one sequence per row (Denoiser::forward).
  auto networks = [&](const Mat& zin, double t, const Mat& e, Mat& out) {
    const double tv = flow ? m.flow_scale * t : t;
    const std::vector<Mat>* res = nullptr;
    if (cn) {
      cn->residuals(zin, tv, e, c.control, w, strength, c.res, c.cn);
      res = &c.res;
    }
    den.forward(zin, tv, e, w, res, out, c.den);
  };
  auto predict_one = [&](const Mat& z, double t, bool conditional, Mat& out) {
    if (conditional) report(step++);
    networks(network_input(z, t), t, conditional ? emb : c.zero, out);
  };
  // DDIM / flow with guidance: the conditional and the unconditional branch as one batch of two sequences
  // (same numbers as two calls; half the weight traffic of the small token stacks).
  c.emb_pair.resize(2, emb.cols());  // once per sampler run, not per step
  c.emb_pair.row(0) = emb;
  c.emb_pair.row(1) = c.zero;
  // Autoguidance (flow): the pair is the backbone's conditional prediction and the guide's on the same text
  // (no ControlNet: its residuals belong to the backbone), and the sampler's combination u + s (c - u) with
  // s = the weight is g + w (c - g).
  const double autoguidance = model.autoguidance_for(p);
  auto predict_pair = [&](const Mat& z, double t, CfgPair, Mat& out_c, Mat& out_u) {
    report(step++);
    const Mat& zin = network_input(z, t);
    if (autoguidance > 0.0) {
      networks(zin, t, emb, out_c);
      m.flow_guide->forward(zin, m.flow_scale * t, emb, std::nullopt, nullptr, out_u, c.guide);
      return;
    }
    networks(zin, t, c.emb_pair, c.pred_pair);
    const Eigen::Index n = z.rows();
    out_c = c.pred_pair.topRows(n);
    out_u = c.pred_pair.bottomRows(n);
  };
  struct Predict {
    decltype(predict_one)& one;
    decltype(predict_pair)& pair;
    void operator()(const Mat& z, double t, bool conditional, Mat& out) { one(z, t, conditional, out); }
    void operator()(const Mat& z, double t, CfgPair tag, Mat& out_c, Mat& out_u) { pair(z, t, tag, out_c, out_u); }
  } predict{predict_one, predict_pair};
  switch (p.sampler) {
    case SamplerKind::LCM:
      lcm_sample(predict, c.z, m.schedule, m.lcm_ts.at(steps), rng, &c.ss);
      break;
    case SamplerKind::DDIM:
      ddim_sample(predict, c.z, m.schedule, steps, guidance, m.ddim_offset, &c.ss);
      break;
    case SamplerKind::Flow:
      if (autoguidance > 0.0)
        flow_sample(predict, c.z, steps, autoguidance, &c.ss);
      else
        flow_sample(predict, c.z, steps, guidance, &c.ss, model.late_guidance_for(p));
      break;
  }
  if (inp && inp->n > 0) {
    // Why a ramp: the flow sampler's own rows follow the known ones closely, and a hard switch from the known
    // rows to the generated ones is a step in the latent that decodes into a velocity jump at the seam.
    for (int i = 0; i < inp->n; ++i) {
      const float wk = std::min(1.0f, static_cast<float>(inp->n - i) / static_cast<float>(inp->ramp + 1));
      if (wk >= 1.0f)
        c.z.row(i) = inp->known.row(i);
      else
        c.z.row(i) = wk * inp->known.row(i) + (1.0f - wk) * c.z.row(i);
    }
  }
}

void check_finite_motion(const Motion& out, const Model& model, const GenerateParams& p, bool control) {
  const double strength = p.strength ? *p.strength : model.defaults().control_strength;
  const double ag = model.autoguidance_for(p);
  BPC_CHECK(out.features.allFinite(), "the generated motion is not finite (NaN or infinity): ",
            ag > 0.0 ? "autoguidance " : "guidance ", ag > 0.0 ? ag : model.guidance_for(p),
            control ? " or control strength " + std::to_string(strength) : std::string(), " is too large for this model");
}

// The seed of window k of a windowed generation: the generation's seed for window 0, then a SplitMix64 step.
std::uint64_t window_seed(std::uint64_t seed, int k) {
  if (k == 0) return seed;
  std::uint64_t z = seed + 0x9E3779B97F4A7C15ull * static_cast<std::uint64_t>(k);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// A windowed generation (Model::plan_windows) into c.next: each window sampled with its segment's embedding,
// its first tokens inpainted from the latent made so far, decoded, and cross-faded into the features.
void generate_windowed_into_next(ContextImpl& c, const GenerateParams& p) {
  const Model& model = c.model;
  const ModelImpl& m = model.impl();
  const std::vector<WindowPlan> plan = model.plan_windows(p);  // validates p
  const detail::ThreadScope threads(c.threads);
  const int td = model.text_dim(), ld = model.latent_dim(), G = model.frames_per_token(), D = model.n_features();
  const int n = p.n_frames, n_tok = (n + G - 1) / G;
  // One embedding per segment (a plain long motion: one segment).
  std::vector<Mat> embs;
  if (p.timeline.empty()) {
    embs.emplace_back();
    if (p.embedding.size() != 0)
      embs[0] = p.embedding;
    else
      m.text.embed(m.vocab, p.text, embs[0], c.te);
  } else {
    for (const auto& seg : p.timeline) {
      embs.emplace_back();
      if (seg.embedding.size() != 0)
        embs.back() = seg.embedding;
      else
        m.text.embed(m.vocab, seg.text, embs.back(), c.te);
    }
  }
  c.zero.setZero(1, td);
  const int k = detail::kind_index(p.sampler);
  const model::PhaseControlNet* cn = p.control.size() != 0 ? m.cn[k].get() : nullptr;
  const int steps = model.steps_for(p);
  const int total = steps * static_cast<int>(plan.size());
  Mat zg = Mat::Zero(n_tok, ld);  // the (un-normalised) latent of the whole motion, token g = frames [g G, g G + G)
  Motion& out = c.next;
  out.features_norm.resize(n, D);
  if (p.prefix.size() != 0) {  // the prefix's features, and the latent of its last whole tokens (up to a window)
    const int P = static_cast<int>(p.prefix.rows()), Pt = P / G * G;
    out.features_norm.topRows(P) = model.normalise(p.prefix);
    const int e0 = std::max(0, Pt - model.max_frames() / G * G);
    Mat mu, logvar;
    m.vae.encode(out.features_norm.middleRows(e0, Pt - e0), mu, logvar, c.vae);
    zg.middleRows(e0 / G, mu.rows()) = mu;
  }
  out.windows = plan;
  out.seam_mismatch.clear();
  Mat f, zd, ctrl;
  Inpaint inp;
  int step = 0;
  for (size_t w = 0; w < plan.size(); ++w) {
    const WindowPlan& win = plan[w];
    const int nt = model.latent_tokens(win.frames), g0 = win.start / G;
    Rng rng(window_seed(p.seed, static_cast<int>(w)));
    c.z.resize(nt, ld);
    rng.normal(c.z.data(), static_cast<size_t>(nt) * static_cast<size_t>(ld));
    inp.n = p.inpaint ? win.inpainted / G : 0;
    inp.ramp = model.inpaint_ramp_for(p);
    if (inp.n > 0) {  // the known tokens, normalised with the window's rows of the latent statistics
      inp.known = (zg.middleRows(g0, inp.n) - m.vae.latent_mean().topRows(inp.n)).cwiseQuotient(
          m.vae.latent_std().topRows(inp.n));
      inp.eps = c.z.topRows(inp.n);
    }
    if (cn) {
      ctrl = p.control.middleRows(win.start, win.frames);
      cn->control_embedding(ctrl, c.control, c.cn);
    }
    run_sampler(c, p, embs[static_cast<size_t>(win.segment)], cn, rng, &inp, step, total);
    zd = c.z;
    m.vae.denormalise_latent_(zd);
    zg.middleRows(g0, nt) = zd;
    m.vae.decode(zd, win.frames, f, c.vae);
    if (win.overlap > 0) {
      const double d2 = (f.topRows(win.overlap) - out.features_norm.middleRows(win.start, win.overlap))
                            .cast<double>()
                            .squaredNorm();
      out.seam_mismatch.push_back(std::sqrt(d2 / (static_cast<double>(win.overlap) * D)));
    }
    for (int t = 0; t < win.frames; ++t) {
      const int g = win.start + t;
      if (t < win.overlap) {  // smoothstep cross-fade from what is there to this window
        const double x = (t + 0.5) / win.overlap;
        const float a = static_cast<float>(x * x * (3.0 - 2.0 * x));
        out.features_norm.row(g) = (1.0f - a) * out.features_norm.row(g) + a * f.row(t);
      } else {
        out.features_norm.row(g) = f.row(t);
      }
    }
  }
  if (c.progress && !c.progress(total, total))
    throw Cancelled("generation cancelled by the progress callback at step " + std::to_string(total) + " of " +
                    std::to_string(total));
  out.features.resize(n, D);
  out.features.array() = (out.features_norm.array().rowwise() * m.std_.array()).rowwise() + m.mean.array();
  out.fps = model.fps();
  out.foot_lock = p.foot_lock;
  check_finite_motion(out, model, p, cn != nullptr);
}

// Generates the features of `p` into c.next; c.last is not touched (a failed call leaves the context's motion
// as it was).
void generate_into_next(ContextImpl& c, const GenerateParams& p) {
  const Model& model = c.model;
  const ModelImpl& m = model.impl();
  if (model.windowed(p)) return generate_windowed_into_next(c, p);
  model.validate(p);  // every size is checked before any buffer is resized
  const detail::ThreadScope threads(c.threads);
  // n latent tokens for the requested length (n_latent unless the VAE's frames_per_token is set).
  const int td = model.text_dim(), n = model.latent_tokens(p.n_frames), ld = model.latent_dim();
  if (p.embedding.size() != 0) {
    c.emb.resize(1, td);
    std::memcpy(c.emb.data(), p.embedding.data(), sizeof(float) * static_cast<size_t>(td));
  } else {
    m.text.embed(m.vocab, p.text, c.emb, c.te);
  }
  c.zero.setZero(1, td);
  Rng rng(p.seed);
  c.z.resize(n, ld);
  rng.normal(c.z.data(), static_cast<size_t>(n * ld));
  if (p.initial_noise.size() != 0) std::memcpy(c.z.data(), p.initial_noise.data(), sizeof(float) * static_cast<size_t>(n * ld));

  const int k = detail::kind_index(p.sampler);
  const model::PhaseControlNet* cn = p.control.size() != 0 ? m.cn[k].get() : nullptr;
  const int steps = model.steps_for(p);
  if (cn) cn->control_embedding(p.control, c.control, c.cn);
  int step = 0;  // conditional evaluations so far: one per sampler step
  run_sampler(c, p, c.emb, cn, rng, nullptr, step, steps);
  if (c.progress && !c.progress(steps, steps))  // the last chance to cancel: the previous motion is still intact
    throw Cancelled("generation cancelled by the progress callback at step " + std::to_string(steps) + " of " +
                    std::to_string(steps));
  m.vae.denormalise_latent_(c.z);
  Motion& out = c.next;
  out.windows.clear();
  out.seam_mismatch.clear();
  m.vae.decode(c.z, p.n_frames, out.features_norm, c.vae);
  out.features.resize(out.features_norm.rows(), out.features_norm.cols());
  out.features.array() = (out.features_norm.array().rowwise() * m.std_.array()).rowwise() + m.mean.array();
  out.fps = model.fps();
  out.foot_lock = p.foot_lock;
  check_finite_motion(out, model, p, cn != nullptr);
}

// A buffer of `like`'s size for `m`, allocated aside first (Eigen's resize frees before it allocates).
void match_size(Mat& m, const Mat& like) {
  if (m.rows() == like.rows() && m.cols() == like.cols()) return;
  Mat fresh(like.rows(), like.cols());
  m.swap(fresh);
}

// c.next becomes the last motion. The old last's buffers become c.next, kept at the new sizes so that the next
// call with the same sizes allocates nothing (a failed allocation there only loses that).
void commit_next(ContextImpl& c) {
  std::swap(c.last, c.next);
  c.has_last = true;
  try {
    match_size(c.next.features_norm, c.last.features_norm);
    match_size(c.next.features, c.last.features);
  } catch (const std::bad_alloc&) {
  }
}

}  // namespace detail

const Motion& Context::generate_features(const GenerateParams& p) {
  detail::generate_into_next(*impl_, p);
  impl_->next.positions.resize(0, 0);  // features only
  impl_->next.rotations.resize(0, 0);
  detail::commit_next(*impl_);
  return impl_->last;
}

const Motion& Context::generate(const GenerateParams& p) {
  detail::generate_into_next(*impl_, p);
  impl_->model.kinematics(impl_->next);
  detail::commit_next(*impl_);
  return impl_->last;
}

const Motion& Context::edit_last(const std::vector<phase::PhaseEdit>& edits, std::vector<PartEditReport>* report) {
  BPC_CHECK(impl_->has_last, "edit_last: no motion generated yet in this context");
  Motion edited = edit_motion(*this, impl_->last, edits, report);
  impl_->last = std::move(edited);
  return impl_->last;
}

void Context::extract_phase(const MatRef& features_norm, phase::PhaseParams& out) {
  const ModelImpl& m = *impl_->model.impl_;
  BPC_CHECK(m.extractor != nullptr, "extract_phase: the model has no phase extractor (component phase_extractor)");
  BPC_CHECK(features_norm.rows() >= 1, "extract_phase: empty motion (0 frames)");
  BPC_CHECK(features_norm.cols() == impl_->model.n_features(), "extract_phase: features have ", features_norm.cols(),
            " columns, the model ", impl_->model.n_features());
  BPC_CHECK(features_norm.allFinite(), "extract_phase: the features contain NaN or infinity");
  const detail::ThreadScope threads(impl_->threads);
  m.extractor->extract(features_norm, out, impl_->pe);
}
phase::PhaseParams Context::extract_phase(const MatRef& features_norm) {
  phase::PhaseParams out;
  extract_phase(features_norm, out);
  return out;
}
phase::PhaseParams Context::extract_phase() {
  BPC_CHECK(impl_->has_last, "extract_phase: no motion generated yet in this context");
  return extract_phase(impl_->last.features_norm);
}

}  // namespace bpc
