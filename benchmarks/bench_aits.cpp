// bench_aits - AITS (average inference time per sentence, MLD / MotionLCM Table 1) of the bpc pipeline, its
// components, and the machine's peak rates.
//
// AITS here = the time from a given text EMBEDDING to the normalised motion features: sampling (every
// denoiser / ControlNet call) + latent un-normalisation + VAE decode, as MLD and MotionLCM define it. Text
// encoding is NOT included (the embedding is passed in, as MotionLCM's AITS excludes CLIP). The `+control`
// pipelines also time the phase extraction of the reference motion (5 body-part PAEs, window 41), the phase
// manifold and the phase encoder (control embedding). Kinematics (joints, rotations) are not included.
// Component rows (LCM's networks, timed the same way): denoiser (one call), controlnet_denoiser (ControlNet
// residuals + one denoiser call), vae_decoder (--frames frames), phase_extraction (five PAEs + manifold).
//
//   ./build-bench/bench_aits --paper build-bench/paper_model --shipped data/model --threads 1,2 --reps 20
//   ./build-bench/bench_aits --paper random --shipped ""       # paper size from random weights made here
//   ./build-bench/bench_aits ... --io build-bench/onnx          # the ONNX export's inputs; bpc's outputs written
//
// First, per thread count: the peak FMA rate (independent FMA chains in registers, AVX-512 / AVX2) and Eigen's
// sgemm rate. Per row / config / thread count: mean, p50, p90 over --reps runs after --warmup runs; from one
// extra run, the heap peak (model weights + workspaces + temporaries: a malloc counter compiled into this
// binary), how much of it that run added above the heap in use before it, and its number of heap allocations;
// achieved GFLOP/s (analytic FLOP count of the matrix products from the model's config) as % of the sgemm
// rate and of the peak FMA rate; and the largest difference between thread counts of the output. Then one
// line per row (scripts/bench_aits.sh and bpc_ref.bench_torch / bench_peers read them):
//   AITS <pipeline> <config> threads=<n> <ms> ms p50=<ms> p90=<ms> gflops=<x> peak=<%>
//   COMPONENT <component> <config> threads=<n> <ms> ms p50=<ms> p90=<ms> gflops=<x> peak=<%>
#include <malloc.h>
#include <sys/resource.h>
#include <unistd.h>
#include <zlib.h>

#if defined(__AVX512F__) || (defined(__AVX2__) && defined(__FMA__))
#include <immintrin.h>
#endif

#include <Eigen/Core>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "bpc/core/config.hpp"
#include "bpc/core/weights.hpp"
#include "bpc/model/all.hpp"
#include "bpc/pipeline.hpp"
#include "peak_fma.hpp"

namespace bpc::detail {
// The loader's checksum (src/pipeline.cpp), reused to write model.json for --paper random.
std::string sha256_hex(const std::string& bytes);
}  // namespace bpc::detail

// ---- heap counter: glibc malloc interposition (live bytes, peak, number of allocations) ----------------------
extern "C" {
void* __libc_malloc(size_t);
void* __libc_calloc(size_t, size_t);
void* __libc_realloc(void*, size_t);
void __libc_free(void*);
void* __libc_memalign(size_t, size_t);
}

namespace heap {
std::atomic<long long> live{0}, peak{0}, count{0};
inline void add(void* p) {
  if (!p) return;
  const long long n = static_cast<long long>(malloc_usable_size(p));
  const long long now = live.fetch_add(n, std::memory_order_relaxed) + n;
  long long pk = peak.load(std::memory_order_relaxed);
  while (now > pk && !peak.compare_exchange_weak(pk, now, std::memory_order_relaxed)) {
  }
  count.fetch_add(1, std::memory_order_relaxed);
}
inline void sub(void* p) {
  if (p) live.fetch_sub(static_cast<long long>(malloc_usable_size(p)), std::memory_order_relaxed);
}
void reset_peak() { peak.store(live.load()); }
}  // namespace heap

extern "C" {
void* malloc(size_t n) {
  void* p = __libc_malloc(n);
  heap::add(p);
  return p;
}
void* calloc(size_t a, size_t b) {
  void* p = __libc_calloc(a, b);
  heap::add(p);
  return p;
}
void* realloc(void* q, size_t n) {
  heap::sub(q);
  void* p = __libc_realloc(q, n);
  if (p) heap::add(p);
  else if (q && n) heap::add(q);  // failed: q still live
  return p;
}
void free(void* p) {
  heap::sub(p);
  __libc_free(p);
}
void* memalign(size_t a, size_t n) {
  void* p = __libc_memalign(a, n);
  heap::add(p);
  return p;
}
void* aligned_alloc(size_t a, size_t n) { return memalign(a, n); }
int posix_memalign(void** out, size_t a, size_t n) {
  void* p = memalign(a, n);
  if (!p) return 12;  // ENOMEM
  *out = p;
  return 0;
}
}

namespace {

using Clock = std::chrono::steady_clock;
using json = nlohmann::json;

double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

// ---- analytic FLOP counts (2 per multiply-add of every matrix product; element-wise work not counted) ------
struct Flops {
  static double mha(double tq, double tk, double d, bool cross) {
    const double proj = cross ? 2 * tq * d * d + 2 * tk * d * 2 * d : 2 * tq * d * 3 * d;
    return proj + 4 * tq * tk * d + 2 * tq * d * d;
  }
  static double skip(double t, double tk, double d, double ff, double layers, bool decoder) {
    const double layer = mha(t, t, d, false) + (decoder ? mha(t, tk, d, true) : 0) + 4 * t * d * ff;
    return layers * layer + (layers - 1) / 2 * 2 * t * 2 * d * d;
  }
  // Denoiser tokens + transformer (+ head).
  static double denoiser(const json& c, bool head) {
    const double n = c["n_latent"], ld = c["latent_dim"], d = c["d_model"], ff = c["ff_size"], L = c["n_layers"];
    const double td = c["time_dim"], tx = c["text_dim"], gd = c.value("guidance_dim", 0);
    const double t = n + 2;
    double f = 2 * n * ld * d + 2 * td * d + 2 * d * d + 2 * gd * td + 2 * tx * d + skip(t, t, d, ff, L, false);
    if (head) f += 2 * n * d * ld;
    return f;
  }
  static double controlnet_step(const json& c) {
    const json& dc = c["denoiser"];
    const double t = static_cast<double>(dc["n_latent"]) + 2, d = dc["d_model"], L = dc["n_layers"];
    return denoiser(dc, false) + L * 2 * t * d * d;
  }
  static double control_embedding(const json& c, double frames) {
    const json& pe = c["phase_encoder"];
    double in = pe["phase_dim"], f = 0;
    const double k = pe["kernel"];
    for (const auto& ch : pe["channels"]) {
      const double out = ch;
      f += 2 * frames * k * in * out;
      in = out;
    }
    const double n = pe["n_latent"], ld = pe["latent_dim"], hid = c["cond_hidden"];
    return f + 2 * n * in * ld + 2 * n * (ld * hid + hid * hid + hid * ld);
  }
  static double vae_decode(const json& c, double frames) {
    const double n = c["n_latent"], ld = c["latent_dim"], d = c["d_model"], ff = c["ff_size"], L = c["n_layers"];
    const double nf = c["nfeats"];
    return 2 * n * ld * d + skip(frames, n, d, ff, L, true) + 2 * frames * d * nf;
  }
  static double phase_extract(const json& c, double frames) {
    const json& pae = c["pae"];
    const double n = pae["window"], hid = pae["hidden"], k = pae["channels"];
    double f = 0;
    for (auto it = c["parts"].begin(); it != c["parts"].end(); ++it) {
      const double cin = static_cast<double>(it.value().size());
      f += 2 * (frames + n - 1) * cin * n * hid;  // tap products of the first conv (all windows at once)
      f += frames * 2 * (n * k) * hid * n;        // second conv per window
      f += frames * k * (n / 2) * 2 * 2 * n;      // DFT bins
    }
    return f;
  }
};

// ---- sgemm reference rate (Eigen, the pipeline's shapes) -----------------------------------------------------
// The machine's rate at n threads: n threads each running their own single-threaded Eigen products at the same
// time (aggregate GFLOP/s; this is how the pipeline uses the cores), best of three shapes. Eigen's own
// multi-threaded GEMM on one product is printed too, for reference.
// GFLOP/s of repeated [m, k] x [k, n] Eigen products on this thread for about `seconds` (after 3 warm-ups).
double gemm_gflops(int m, int k, int n, double seconds) {
  bpc::Mat a = bpc::Mat::Random(m, k), b = bpc::Mat::Random(k, n), c(m, n);
  for (int i = 0; i < 3; ++i) c.noalias() = a * b;
  long iters = 0;
  const auto t0 = Clock::now();
  double el = 0;
  while ((el = ms_since(t0)) < seconds * 1000.0) {
    c.noalias() = a * b;
    ++iters;
  }
  return 2.0 * m * k * n * iters / (el * 1e-3) * 1e-9;
}

double sgemm_rate(int threads, double seconds, double* eigen_mt) {
  struct S {
    int m, k, n;
  };
  const S shapes[] = {{196, 256, 1024}, {196, 1024, 256}, {256, 256, 768}};
  double best = 0, best_mt = 0;
  for (const S& s : shapes) {
    double total = 0;
#pragma omp parallel num_threads(threads) reduction(+ : total)
    {
#ifdef _OPENMP
      omp_set_num_threads(1);
#endif
      total += gemm_gflops(s.m, s.k, s.n, seconds / 6);
    }
    best = std::max(best, total);
    Eigen::setNbThreads(threads);
    best_mt = std::max(best_mt, gemm_gflops(s.m, s.k, s.n, seconds / 6));
    Eigen::setNbThreads(0);
  }
  if (eigen_mt) *eigen_mt = best_mt;
  return best;
}

// ---- peak FMA rate (the machine's ceiling for float32 multiply-adds; benchmarks/peak_fma.hpp) --------------
using bpc_bench::fma_chains;
using bpc_bench::kChains;
using bpc_bench::kFmaIsa;
using bpc_bench::kLanes;

// Aggregate GFLOP/s of `threads` threads each running fma_chains for about `seconds` (after a warm-up that
// lets the clock and the AVX-512 licence settle).
double fma_peak(int threads, double seconds) {
  double total = 0;
  volatile float sink = 0;
#pragma omp parallel num_threads(threads) reduction(+ : total)
  {
    constexpr long chunk = 1L << 20;
    float acc = fma_chains(chunk);
    long iters = 0;
    const auto t0 = Clock::now();
    double el = 0;
    while ((el = ms_since(t0)) < seconds * 1000.0) {
      acc += fma_chains(chunk);
      iters += chunk;
    }
    sink = sink + acc;
    total += 2.0 * kChains * kLanes * static_cast<double>(iters) / (el * 1e-3) * 1e-9;
  }
  (void)sink;
  return total;
}

struct Row {
  std::string pipeline, config;
  bool component = false;  // a component row (one network call / the phase extraction), not an AITS row
  int threads = 1;
  double mean = 0, p50 = 0, p90 = 0, gflop = 0, peak_mb = 0, extra_mb = 0, allocs = 0, sgemm = 0, fma = 0;
  int reps = 0;
};

double pct(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const size_t i = static_cast<size_t>(pos);
  const double f = pos - static_cast<double>(i);
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v[i];
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string x;
  while (std::getline(ss, x, sep))
    if (!x.empty()) out.push_back(x);
  return out;
}

const json* component(const bpc::Model& m, const std::string& name, json& store) {
  for (const auto& c : m.components())
    if (c.name == name) {
      store = json::parse(c.config_json);
      return &store;
    }
  return nullptr;
}

// ---- the exported graphs' tensors (tools/bpc_ref/export_onnx.py: manifest.json + raw little-endian float32) --
// A tensor [d0, ..., dk] is read as a Mat [numel / dk, dk] (batch 1: the leading 1 drops out).
struct IoDir {
  std::string dir;
  json manifest;

  bool has(const std::string& graph) const { return !dir.empty() && manifest["graphs"].contains(graph); }
  const json* find(const std::string& graph, const char* key, const std::string& name) const {
    if (!has(graph)) return nullptr;
    for (const auto& t : manifest["graphs"][graph][key])
      if (t["name"] == name) return &t;
    return nullptr;
  }
  // Input `name` of `graph`, or `fallback` when there is no --io directory or no such graph.
  bpc::Mat input(const std::string& graph, const std::string& name, const bpc::Mat& fallback) const {
    const json* t = find(graph, "inputs", name);
    if (!t) return fallback;
    std::int64_t n = 1;
    for (auto d : (*t)["shape"]) n *= d.get<std::int64_t>();
    const std::int64_t cols = (*t)["shape"].empty() ? 1 : (*t)["shape"].back().get<std::int64_t>();
    bpc::Mat m(n / cols, cols);
    const std::string path = dir + "/" + (*t)["file"].get<std::string>();
    std::ifstream f(path, std::ios::binary);
    f.read(reinterpret_cast<char*>(m.data()), static_cast<std::streamsize>(sizeof(float) * static_cast<size_t>(n)));
    if (!f) {
      std::fprintf(stderr, "bench_aits: cannot read %s (%lld floats)\n", path.c_str(), static_cast<long long>(n));
      std::exit(1);
    }
    return m;
  }
  // Writes bpc's value of output `name` of `graph` beside PyTorch's: <graph>.<name>.bpc.bin.
  void output(const std::string& graph, const std::string& name, const bpc::Mat& m) const {
    const json* t = find(graph, "outputs", name);
    if (!t) return;
    std::int64_t n = 1;
    for (auto d : (*t)["shape"]) n *= d.get<std::int64_t>();
    std::string file = (*t)["file"].get<std::string>();
    file = file.substr(0, file.size() - 4) + ".bpc.bin";
    if (n != m.size()) {
      std::fprintf(stderr, "bench_aits: %s %s: bpc has %lld values, the graph %lld: not written\n", graph.c_str(),
                   name.c_str(), static_cast<long long>(m.size()), static_cast<long long>(n));
      return;
    }
    std::ofstream f(dir + "/" + file, std::ios::binary);
    f.write(reinterpret_cast<const char*>(m.data()), static_cast<std::streamsize>(sizeof(float) * m.size()));
  }
};

// The LCM components the component rows run, built from the model directory's files (Model keeps its own
// private; the extra copy costs memory, ~100 MB at paper size, not time).
struct LcmComponents {
  bpc::model::Denoiser den;
  bpc::model::PhaseControlNet cn;
  bpc::model::MotionVAE vae;
  bool has_cn = false;
  double t = 0, w = 0, strength = 1;

  static bool load(const bpc::Model& m, LcmComponents& out) {
    auto build = [&](const std::string& name, auto make) {
      for (const auto& c : m.components())
        if (c.name == name) {
          make(bpc::Config::parse(c.config_json, name), bpc::WeightMap::load(m.dir() + "/" + c.file));
          return true;
        }
      return false;
    };
    if (!build("denoiser_lcm", [&](const bpc::Config& c, bpc::WeightMap w) { out.den = bpc::model::Denoiser(c, w); }) ||
        !build("vae", [&](const bpc::Config& c, bpc::WeightMap w) { out.vae = bpc::model::MotionVAE(c, w); }))
      return false;
    out.has_cn = build("controlnet_lcm",
                       [&](const bpc::Config& c, bpc::WeightMap w) { out.cn = bpc::model::PhaseControlNet(c, w); });
    const json meta = json::parse(std::ifstream(m.dir() + "/model.json"));
    out.t = meta["schedule"].contains("lcm_timesteps") ? meta["schedule"]["lcm_timesteps"]["1"][0].get<double>() : 799.0;
    out.w = m.defaults().lcm_guidance;
    out.strength = m.defaults().control_strength;
    return true;
  }
};

bpc::Mat normals(std::uint64_t seed, std::int64_t rows, std::int64_t cols, float scale) {
  bpc::Mat m(rows, cols);
  bpc::Rng rng(seed);
  rng.normal(m.data(), static_cast<size_t>(m.size()));
  return m * scale;
}

bool is_component(const std::string& name) {
  return name == "denoiser" || name == "controlnet_denoiser" || name == "vae_decoder" || name == "phase_extraction";
}

// ---- --paper random: the paper-size model from seeded random weights, written by this binary ----------------
// The sizes of tools/bpc_ref/make_paper_model.py (docs/performance.md, "The paper-size model"); the weights are
// WeightMap::synthetic's (uniform in +-1/sqrt(last dim), deterministic in seed and name), not PyTorch's
// initialisation, so the numbers differ from the Python model's but the work is the same. The model is written
// as a model directory (.npz per component + model.json with checksums) and loaded by bpc::Model::load like
// any other: the rows then run exactly the library's code. The ORT / PyTorch comparison (scripts/bench_aits.sh)
// keeps the Python-made directory, so that all three run the same weights.
namespace paper {
constexpr int kD = 256, kHeads = 4, kFF = 1024, kLayers = 9, kNLatent = 16, kLatentDim = 32, kMaxFrames = 196,
              kNFeats = 257, kTimeDim = 768, kGuidanceDim = 256, kTextDim = 768;

json denoiser_cfg(int guidance_dim) {
  return {{"n_latent", kNLatent}, {"latent_dim", kLatentDim}, {"d_model", kD}, {"n_heads", kHeads}, {"ff_size", kFF},
          {"n_layers", kLayers}, {"text_dim", kTextDim}, {"time_dim", kTimeDim}, {"guidance_dim", guidance_dim}};
}
json controlnet_cfg(int guidance_dim) {
  return {{"denoiser", denoiser_cfg(guidance_dim)},
          {"cond_hidden", kD},
          {"phase_encoder",
           {{"phase_dim", 5 * 2 * 2}, {"channels", {64, 64}}, {"kernel", 3}, {"n_latent", kNLatent},
            {"latent_dim", kLatentDim}}}};
}
// bpc_ref.train.part_feature_indices: each body part's root-frame joint velocities (local_vel group, 3 per joint).
json part_features(const json& skel) {
  int start = -1;
  for (const auto& g : skel["feature_groups"])
    if (g["name"] == "local_vel") start = g["start"];
  std::vector<std::string> joints = skel["joints"];
  json parts = json::object();
  for (const char* p : {"left_up", "right_up", "left_low", "right_low", "trunk"}) {
    json idx = json::array();
    for (const auto& j : skel["body_parts"][p]) {
      const auto at = std::find(joints.begin(), joints.end(), j.get<std::string>()) - joints.begin();
      for (int c = 0; c < 3; ++c) idx.push_back(start + 3 * static_cast<int>(at) + c);
    }
    parts[p] = idx;
  }
  return parts;
}

void put(std::string& b, std::uint64_t v, int bytes) {
  for (int i = 0; i < bytes; ++i) b.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}
// An uncompressed .npz (zip, stored entries) of float32 arrays; what bpc::NpzFile reads.
std::string npz_bytes(const std::map<std::string, bpc::NpyArray>& arrays) {
  std::string zip, dir;
  int n = 0;
  for (const auto& [name, a] : arrays) {
    std::string shape = "(";
    for (auto d : a.shape) shape += std::to_string(d) + ", ";
    if (a.shape.size() > 1) shape.resize(shape.size() - 2);
    else if (a.shape.size() == 1) shape.resize(shape.size() - 1);
    shape += ")";
    std::string h = "{'descr': '<f4', 'fortran_order': False, 'shape': " + shape + ", }";
    while ((10 + h.size() + 1) % 64) h += ' ';
    h += '\n';
    std::string npy = "\x93NUMPY\x01";
    npy.push_back('\0');
    put(npy, h.size(), 2);
    npy += h;
    npy.append(reinterpret_cast<const char*>(a.raw.data()), a.raw.size());
    const std::string file = name + ".npy";
    const auto crc = static_cast<std::uint32_t>(
        crc32(0L, reinterpret_cast<const Bytef*>(npy.data()), static_cast<uInt>(npy.size())));
    const auto off = static_cast<std::uint32_t>(zip.size());
    put(zip, 0x04034b50, 4), put(zip, 20, 2), put(zip, 0, 2), put(zip, 0, 2), put(zip, 0, 4);  // local header
    put(zip, crc, 4), put(zip, npy.size(), 4), put(zip, npy.size(), 4), put(zip, file.size(), 2), put(zip, 0, 2);
    zip += file + npy;
    put(dir, 0x02014b50, 4), put(dir, 20, 2), put(dir, 20, 2), put(dir, 0, 2), put(dir, 0, 2), put(dir, 0, 4);
    put(dir, crc, 4), put(dir, npy.size(), 4), put(dir, npy.size(), 4), put(dir, file.size(), 2), put(dir, 0, 2);
    put(dir, 0, 2), put(dir, 0, 2), put(dir, 0, 2), put(dir, 0, 4), put(dir, off, 4);
    dir += file;
    ++n;
  }
  const auto at = static_cast<std::uint32_t>(zip.size());
  zip += dir;
  put(zip, 0x06054b50, 4), put(zip, 0, 2), put(zip, 0, 2), put(zip, n, 2), put(zip, n, 2);
  put(zip, dir.size(), 4), put(zip, at, 4), put(zip, 0, 2);
  return zip;
}

void write_file(const std::string& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!f) {
    std::fprintf(stderr, "bench_aits: cannot write %s\n", path.c_str());
    std::exit(1);
  }
}

// Writes the model into `dir` (created); `skeleton` is data/skeleton.json.
void write_random_model(const std::string& dir, const std::string& skeleton, std::uint64_t seed) {
  std::filesystem::create_directories(dir);
  const json skel = json::parse(std::ifstream(skeleton));
  const std::vector<std::string> words = {"<pad>", "<unk>", "a",     "person", "walks", "forward", "runs",
                                          "jumps", "waves", "the",   "right",  "left",  "hand",    "and",
                                          "turns", "around", "kicks", "dances", "slowly", "quickly"};
  const json comps = {
      {"vae",
       {{"nfeats", kNFeats}, {"d_model", kD}, {"n_heads", kHeads}, {"ff_size", kFF}, {"n_layers", kLayers},
        {"n_latent", kNLatent}, {"latent_dim", kLatentDim}, {"max_frames", kMaxFrames}}},
      {"text_encoder",
       {{"vocab_size", words.size()}, {"d_model", kD}, {"n_heads", kHeads}, {"ff_size", kFF}, {"n_layers", 3},
        {"max_words", 24}, {"text_dim", kTextDim}}},
      {"denoiser_ddpm", denoiser_cfg(0)},
      {"denoiser_lcm", denoiser_cfg(kGuidanceDim)},
      {"denoiser_flow", denoiser_cfg(0)},
      {"phase_extractor",
       {{"parts", part_features(skel)},
        {"with_offset", false},
        {"pae", {{"hidden", 16}, {"channels", 2}, {"window", 41}, {"fps", 20}}}}},
      {"controlnet_lcm", controlnet_cfg(kGuidanceDim)},
      {"controlnet_flow", controlnet_cfg(0)}};
  json meta = {{"name", "bpc-paper-size-random-cpp"},
               {"format_version", bpc::kModelFormatVersion},
               {"fps", 20},
               {"licence", "random weights (benchmark only)"},
               {"skeleton", "skeleton.json"},
               {"vocabulary", words},
               {"unconditional_text", "zeros"},
               {"schedule",
                {{"num_train_steps", 1000}, {"beta_start", 0.00085}, {"beta_end", 0.012},
                 {"beta_schedule", "scaled_linear"}, {"ddim_steps_offset", 1},
                 {"lcm_timesteps", {{"1", {799}}, {"2", {699, 299}}, {"4", {699, 399, 299, 299}}}},
                 {"lcm_sigma_data", 0.5}, {"lcm_timestep_scaling", 10.0}, {"flow_time_scale", 1000.0}}},
               {"sampling",
                {{"ddim_steps", 50}, {"ddim_guidance", 7.5}, {"lcm_steps", 1}, {"lcm_guidance", 7.5},
                 {"flow_steps", 20}, {"flow_guidance", 5.0}, {"control_strength", 1.0}}},
               {"components", json::object()}};
  auto add = [&](const std::string& file, const std::string& bytes) {
    write_file(dir + "/" + file, bytes);
    return json{{"file", file}, {"sha256", bpc::detail::sha256_hex(bytes)}};
  };
  {
    std::map<std::string, bpc::NpyArray> st;
    st.emplace("mean", bpc::make_f32_array({kNFeats}, std::vector<float>(kNFeats, 0.0f)));
    st.emplace("std", bpc::make_f32_array({kNFeats}, std::vector<float>(kNFeats, 1.0f)));
    meta["motion_stats"] = add("motion_stats.npz", npz_bytes(st));
  }
  std::uint64_t s = seed;
  for (auto it = comps.begin(); it != comps.end(); ++it) {
    const std::string& name = it.key();
    // Building the component from a synthetic map makes every tensor it takes, with its name and shape.
    bpc::WeightMap w = bpc::WeightMap::synthetic(++s);
    const bpc::Config cfg = bpc::Config::parse(it.value().dump(), name);
    if (name == "vae") bpc::model::MotionVAE(cfg, w);
    else if (name == "text_encoder") bpc::model::TextEncoder(cfg, w);
    else if (name.rfind("denoiser_", 0) == 0) bpc::model::Denoiser(cfg, w);
    else if (name.rfind("controlnet_", 0) == 0) bpc::model::PhaseControlNet(cfg, w);
    else bpc::model::PhaseExtractor(cfg, w);
    std::map<std::string, bpc::NpyArray> tensors = w.synthetic_tensors();
    if (name == "vae") {  // latent statistics as make_paper_model.py: mean 0, std 1
      tensors["latent_mean"] = bpc::make_f32_array({kNLatent, kLatentDim}, std::vector<float>(kNLatent * kLatentDim, 0.0f));
      tensors["latent_std"] = bpc::make_f32_array({kNLatent, kLatentDim}, std::vector<float>(kNLatent * kLatentDim, 1.0f));
    }
    json entry = add(name + ".npz", npz_bytes(tensors));
    entry["config"] = it.value();
    meta["components"][name] = entry;
  }
  std::filesystem::copy_file(skeleton, dir + "/skeleton.json", std::filesystem::copy_options::overwrite_existing);
  write_file(dir + "/model.json", meta.dump(1));
}
}  // namespace paper

void usage() {
  std::puts(
      "bench_aits [--paper DIR] [--shipped DIR] [--threads 1,2] [--reps 20] [--warmup 3] [--frames 196]\n"
      "           [--pipelines lcm1,lcm1+control,ddim50,flow,flow+control,denoiser,controlnet_denoiser,vae_decoder,\n"
      "            phase_extraction] [--reps-long 5] [--sgemm-seconds 1] [--fma-seconds 0.5] [--io DIR]\n"
      "  Component rows (timed like the pipelines, LCM components): denoiser (one denoiser_lcm call),\n"
      "  controlnet_denoiser (controlnet_lcm residuals + one denoiser call), vae_decoder (--frames frames),\n"
      "  phase_extraction (five body-part PAEs + manifold; `phase` is an alias).\n"
      "  --io DIR: the ONNX export's directory (tools/bpc_ref/export_onnx.py): the paper config's rows take its\n"
      "  saved inputs, and bpc's outputs for them are written there as <graph>.<tensor>.bpc.bin.\n"
      "  --reps-long: repetitions for the long pipelines (ddim50, flow, flow+control); an empty DIR skips a config.\n"
      "  --paper random[:SEED]: the paper-size model from seeded random weights made here (no Python needed), written\n"
      "  to --random-dir (default: a temporary directory, removed at exit); --skeleton: data/skeleton.json.");
}

}  // namespace

static int run(int argc, char** argv) {
  std::string paper_dir = "build-bench/paper_model", shipped_dir = "data/model", io_dir, random_dir;
  std::string skeleton = BPC_SOURCE_DIR "/data/skeleton.json";
  std::vector<int> threads = {1, 2};
  std::vector<std::string> pipelines = {"lcm1",     "lcm1+control",        "ddim50",      "flow",
                                        "flow+control", "denoiser", "controlnet_denoiser", "vae_decoder",
                                        "phase_extraction"};
  int reps = 20, reps_long = 5, warmup = 3, frames = 196;
  double sgemm_seconds = 1.0, fma_seconds = 0.5;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "bench_aits: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--paper") paper_dir = next();
    else if (a == "--shipped") shipped_dir = next();
    else if (a == "--threads") {
      threads.clear();
      for (auto& t : split(next(), ',')) threads.push_back(std::stoi(t));
    } else if (a == "--pipelines") pipelines = split(next(), ',');
    else if (a == "--reps") reps = std::stoi(next());
    else if (a == "--reps-long") reps_long = std::stoi(next());
    else if (a == "--warmup") warmup = std::stoi(next());
    else if (a == "--frames") frames = std::stoi(next());
    else if (a == "--sgemm-seconds") sgemm_seconds = std::stod(next());
    else if (a == "--fma-seconds") fma_seconds = std::stod(next());
    else if (a == "--io") io_dir = next();
    else if (a == "--random-dir") random_dir = next();
    else if (a == "--skeleton") skeleton = next();
    else {
      usage();
      return a == "--help" || a == "-h" ? 0 : 2;
    }
  }
  for (auto& pl : pipelines)
    if (pl == "phase") pl = "phase_extraction";
  // --paper random[:SEED]: write the random model first, then load it as any model directory.
  struct RemoveAtExit {
    std::string dir;
    ~RemoveAtExit() {
      std::error_code ec;
      if (!dir.empty()) std::filesystem::remove_all(dir, ec);
    }
  } tmp_model;
  if (paper_dir.rfind("random", 0) == 0) {
    const std::uint64_t seed = paper_dir.size() > 7 ? std::stoull(paper_dir.substr(7)) : 0;
    if (random_dir.empty()) {
      random_dir = (std::filesystem::temp_directory_path() / ("bpc-paper-random-" + std::to_string(getpid()))).string();
      tmp_model.dir = random_dir;
    }
    const auto t0 = Clock::now();
    paper::write_random_model(random_dir, skeleton, seed);
    std::printf("paper model: random weights (seed %llu) made here, written to %s in %.1f s\n",
                static_cast<unsigned long long>(seed), random_dir.c_str(), ms_since(t0) * 1e-3);
    paper_dir = random_dir;
  }
  IoDir io;
  if (!io_dir.empty()) {
    std::ifstream f(io_dir + "/manifest.json");
    if (!f) {
      std::fprintf(stderr, "bench_aits: --io %s: no manifest.json (run python -m bpc_ref.export_onnx first)\n",
                   io_dir.c_str());
      return 2;
    }
    io.dir = io_dir;
    io.manifest = json::parse(f);
  }

  std::vector<Row> rows;
  std::vector<std::pair<int, double>> sgemm, fma;
  // Output of the last run per pipeline/config at the first thread count: results must not depend on the
  // thread count beyond float rounding.
  std::vector<std::pair<std::string, bpc::Mat>> first_out;
  std::vector<std::string> checks;
  for (int nt : threads) {
    const double peak = fma_peak(nt, fma_seconds);
    fma.emplace_back(nt, peak);
    std::printf("peak FMA (%s, %d independent register chains per thread) threads=%d: %.1f GFLOP/s\n", kFmaIsa,
                kChains, nt, peak);
    double mt = 0;
    const double r = sgemm_rate(nt, sgemm_seconds, &mt);
    sgemm.emplace_back(nt, r);
    std::printf("sgemm (Eigen, best of 196x256x1024 / 196x1024x256 / 256x256x768) threads=%d: %.1f GFLOP/s "
                "(%d independent single-threaded products at once; Eigen's own %d-thread GEMM: %.1f; %.0f %% of peak)\n",
                nt, r, nt, nt, mt, 100.0 * r / peak);
  }
  std::fflush(stdout);

  const std::pair<std::string, std::string> configs[] = {{"paper", paper_dir}, {"shipped", shipped_dir}};
  for (const auto& [cname, dir] : configs) {
    if (dir.empty()) continue;
    {
      std::ifstream probe(dir + "/model.json");
      if (!probe.good()) {
        std::printf("config %s: no model at '%s' (model.json missing): skipped\n", cname.c_str(), dir.c_str());
        continue;
      }
    }
    const bpc::Model model = bpc::Model::load(dir);
    json jv, jd[3], jc[2], jp;
    const json* vae = component(model, "vae", jv);
    const json* den_ddpm = component(model, "denoiser_ddpm", jd[0]);
    const json* den_lcm = component(model, "denoiser_lcm", jd[1]);
    const json* den_flow = component(model, "denoiser_flow", jd[2]);
    const json* cn_lcm = component(model, "controlnet_lcm", jc[0]);
    const json* cn_flow = component(model, "controlnet_flow", jc[1]);
    const json* pe = component(model, "phase_extractor", jp);
    const int T = std::min(frames, model.max_frames());
    std::printf("config %s: '%s' (%s), %d frames, text_dim %d, latent [%d, %d], features %d\n", cname.c_str(),
                dir.c_str(), model.name().c_str(), T, model.text_dim(), model.n_latent(), model.latent_dim(),
                model.n_features());
    // The exported inputs belong to the paper model (export_onnx.py runs on it); other configs draw their own.
    const IoDir none;
    const int io_frames = io.dir.empty() ? -1 : io.manifest.value("frames", -1);
    const IoDir& in = cname == "paper" && T == io_frames ? io : none;
    if (!io.dir.empty() && &in != &io)
      std::printf("  --io %s: not used for config %s (exported for the paper model at %d frames)\n", io.dir.c_str(),
                  cname.c_str(), io_frames);
    const int n_tok = model.latent_tokens(T);
    const bpc::Mat emb = in.input("lcm1", "text_emb", normals(123, 1, model.text_dim(), 0.5f));
    // z_T of the LCM pipelines when the export gave one (else drawn from the seed), and the components' latent.
    const bpc::Mat z_given = in.input("lcm1", "z", bpc::Mat());
    const bpc::Mat z = in.input("denoiser", "z", normals(5, n_tok, model.latent_dim(), 1.0f));
    bool wrote_io = false;
    for (int nt : threads) {
#ifdef _OPENMP
      omp_set_num_threads(nt);
#endif
      bpc::Context ctx(model);
      // Reference motion for the control pipelines and the phase extraction (untimed): an LCM generation.
      bpc::Mat ref;
      if (model.has_sampler(bpc::SamplerKind::LCM)) {
        bpc::GenerateParams g;
        g.embedding = emb;
        g.n_frames = T;
        g.seed = 99;
        g.sampler = bpc::SamplerKind::LCM;
        ref = ctx.generate_features(g).features_norm;
      }
      ref = in.input("lcm1+control", "ref_features", ref);
      // Component inputs: the LCM step's timestep and guidance, and the control embedding of the reference.
      bpc::model::Denoiser::Workspace den_ws;
      bpc::model::PhaseControlNet::Workspace cn_ws;
      bpc::model::MotionVAE::Workspace vae_ws;
      std::vector<bpc::Mat> res;
      bpc::Mat comp_out, control;
      // The component rows' own copy of the LCM networks: loaded at the first component row of this thread count
      // and freed after the last, so that the pipeline rows before it (the default order) keep the heap figures
      // of the library alone. Also the control embedding of the reference and the LCM step's timestep and w.
      std::unique_ptr<LcmComponents> lc;
      bool lc_tried = false;
      double t_val = 0, w_val = 0;
      auto components = [&]() -> LcmComponents* {
        if (lc_tried) return lc.get();
        lc_tried = true;
        auto c = std::make_unique<LcmComponents>();
        if (!LcmComponents::load(model, *c)) return nullptr;
        lc = std::move(c);
        t_val = in.input("denoiser", "timestep", bpc::Mat::Constant(1, 1, static_cast<float>(lc->t)))(0, 0);
        w_val = in.input("denoiser", "guidance", bpc::Mat::Constant(1, 1, static_cast<float>(lc->w)))(0, 0);
        if (lc->has_cn && pe && ref.size()) {
          lc->cn.control_embedding(model.manifold(ctx.extract_phase(ref)), control, cn_ws);
          control = in.input("controlnet_denoiser", "control", control);
        }
        return lc.get();
      };
      for (const std::string& pl : pipelines) {
        bpc::GenerateParams p;
        p.embedding = emb;
        p.n_frames = T;
        p.seed = 7;
        bool control_pl = false;
        double flops = 0;
        const json* dj = nullptr;
        const json* cj = nullptr;
        const bool comp = is_component(pl);
        if (pl == "lcm1" || pl == "lcm1+control") {
          p.sampler = bpc::SamplerKind::LCM;
          p.steps = 1;
          if (z_given.size()) p.initial_noise = z_given;
          dj = den_lcm;
          cj = cn_lcm;
          control_pl = pl == "lcm1+control";
        } else if (pl == "ddim50") {
          p.sampler = bpc::SamplerKind::DDIM;
          p.steps = 50;
          dj = den_ddpm;
        } else if (pl == "flow" || pl == "flow+control") {
          p.sampler = bpc::SamplerKind::Flow;
          dj = den_flow;
          cj = cn_flow;
          control_pl = pl == "flow+control";
        } else if (comp) {
          p.sampler = bpc::SamplerKind::LCM;
          p.steps = 1;
          dj = den_lcm;
          cj = cn_lcm;
        } else {
          std::fprintf(stderr, "bench_aits: unknown pipeline '%s'\n", pl.c_str());
          return 2;
        }
        const bool missing =
            !model.has_sampler(p.sampler) || !dj || (control_pl && (!model.has_control(p.sampler) || !cj || !pe)) ||
            (pl == "phase_extraction" && (!pe || ref.size() == 0)) ||
            ((pl == "denoiser" || pl == "vae_decoder") && !components()) ||
            (pl == "controlnet_denoiser" && (!components() || !lc->has_cn || control.size() == 0));
        if (missing) {
          std::printf("  %s %s: the model lacks a component: skipped\n", pl.c_str(), cname.c_str());
          continue;
        }
        const int steps = model.steps_for(p);
        const double guidance = model.guidance_for(p);
        const int calls = steps * (p.sampler != bpc::SamplerKind::LCM && guidance != 1.0 ? 2 : 1);
        flops = calls * Flops::denoiser(*dj, true) + Flops::vae_decode(*vae, T);
        if (control_pl) flops += calls * Flops::controlnet_step(*cj) + Flops::control_embedding(*cj, T) +
                                 Flops::phase_extract(*pe, T);
        if (pl == "denoiser") flops = Flops::denoiser(*dj, true);
        if (pl == "controlnet_denoiser") flops = Flops::denoiser(*dj, true) + Flops::controlnet_step(*cj);
        if (pl == "vae_decoder") flops = Flops::vae_decode(*vae, T);
        if (pl == "phase_extraction") flops = Flops::phase_extract(*pe, T);
        // One timed unit of work; `out` afterwards points at its result (compared between thread counts and
        // written for --io).
        const bpc::Mat* out = nullptr;
        bpc::Mat manifold;
        auto run_once = [&]() {
          if (pl == "denoiser") {
            lc->den.forward(z, t_val, emb, w_val, nullptr, comp_out, den_ws);
            out = &comp_out;
          } else if (pl == "controlnet_denoiser") {
            lc->cn.residuals(z, t_val, emb, control, w_val, lc->strength, res, cn_ws);
            lc->den.forward(z, t_val, emb, w_val, &res, comp_out, den_ws);
            out = &comp_out;
          } else if (pl == "vae_decoder") {
            lc->vae.decode(z, T, comp_out, vae_ws);
            out = &comp_out;
          } else if (pl == "phase_extraction") {
            manifold = model.manifold(ctx.extract_phase(ref));
            out = &manifold;
          } else {
            if (control_pl) p.control = model.manifold(ctx.extract_phase(ref));
            out = &ctx.generate_features(p).features_norm;
          }
        };
        const bool long_pl = steps > 4;
        const int n_reps = long_pl ? reps_long : reps, n_warm = long_pl ? std::min(warmup, 1) : warmup;
        for (int i = 0; i < n_warm; ++i) run_once();
        // One run measured for memory (heap peak above the live baseline, allocations).
        p.control = bpc::Mat();
        const long long base = heap::live.load(), c0 = heap::count.load();
        heap::reset_peak();
        run_once();
        const double peak_mb = static_cast<double>(heap::peak.load()) / (1 << 20);
        const double extra_mb = static_cast<double>(heap::peak.load() - base) / (1 << 20);
        const double allocs = static_cast<double>(heap::count.load() - c0);
        std::vector<double> t;
        for (int i = 0; i < n_reps; ++i) {
          const auto t0 = Clock::now();
          run_once();
          t.push_back(ms_since(t0));
        }
        {
          const std::string key = pl + " " + cname;
          const bpc::Mat& got = *out;
          bool found = false;
          for (auto& [k, m] : first_out)
            if (k == key) {
              found = true;
              char buf[256];
              std::snprintf(buf, sizeof buf, "thread-count check %s: threads=%d vs threads=%d max |diff| %.3g (max |x| %.3g)",
                            key.c_str(), nt, threads[0], static_cast<double>((got - m).cwiseAbs().maxCoeff()),
                            static_cast<double>(m.cwiseAbs().maxCoeff()));
              checks.push_back(buf);
            }
          if (!found) first_out.emplace_back(key, got);
          // bpc's outputs for the exported inputs (first thread count only).
          if (nt == threads[0] && in.has(pl)) {
            in.output(pl, in.manifest["graphs"][pl]["outputs"][0]["name"], got);  // the row's result is the first
            if (pl == "phase_extraction") {
              const bpc::phase::PhaseParams ph = ctx.extract_phase(ref);
              in.output(pl, "A", ph.A);
              in.output(pl, "F", ph.F);
              in.output(pl, "B", ph.B);
            }
            wrote_io = true;
          }
        }
        Row r;
        r.pipeline = pl;
        r.config = cname;
        r.component = comp;
        r.threads = nt;
        r.reps = n_reps;
        double sum = 0;
        for (double x : t) sum += x;
        r.mean = sum / static_cast<double>(t.size());
        r.p50 = pct(t, 0.5);
        r.p90 = pct(t, 0.9);
        r.gflop = flops * 1e-9;
        r.peak_mb = peak_mb;
        r.extra_mb = extra_mb;
        r.allocs = allocs;
        for (auto& s : sgemm)
          if (s.first == nt) r.sgemm = s.second;
        for (auto& s : fma)
          if (s.first == nt) r.fma = s.second;
        rows.push_back(r);
        std::printf("  %-19s %-7s threads=%d  mean %8.2f ms  p50 %8.2f  p90 %8.2f  (%d runs)\n", pl.c_str(),
                    cname.c_str(), nt, r.mean, r.p50, r.p90, n_reps);
        std::fflush(stdout);
      }
    }
    if (wrote_io) std::printf("  bpc's outputs for the exported inputs written to %s (*.bpc.bin)\n", io.dir.c_str());
  }

  struct rusage ru {};
  getrusage(RUSAGE_SELF, &ru);
  std::printf("\n| row | config | threads | mean ms | p50 ms | p90 ms | GFLOP | GFLOP/s | %% of sgemm | %% of peak FMA "
              "| heap peak MB | +MB in run | allocs/run |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const Row& r : rows) {
    const double rate = r.gflop / (r.mean * 1e-3);
    std::printf("| %s%s | %s | %d | %.2f | %.2f | %.2f | %.3f | %.1f | %.0f %% | %.0f %% | %.1f | %.2f | %.0f |\n",
                r.pipeline.c_str(), r.component ? " (component)" : "", r.config.c_str(), r.threads, r.mean, r.p50,
                r.p90, r.gflop, rate, 100.0 * rate / r.sgemm, 100.0 * rate / r.fma, r.peak_mb, r.extra_mb, r.allocs);
  }
  std::printf("\nprocess peak RSS (ru_maxrss, all configs loaded in turn): %.1f MB\n",
              static_cast<double>(ru.ru_maxrss) / 1024.0);
  for (const auto& c : checks) std::printf("%s\n", c.c_str());
  for (const auto& s : fma)
    std::printf("PEAK threads=%d %.1f GFLOP/s (%s FMA, %d register chains per thread)\n", s.first, s.second, kFmaIsa,
                kChains);
  for (const auto& s : sgemm)
    std::printf("SGEMM threads=%d %.1f GFLOP/s (aggregate of %d single-threaded Eigen products)\n", s.first,
                s.second, s.first);
  // Machine-readable rows: AITS for the pipelines (the format bench_torch.py merges), COMPONENT for the rest.
  for (const Row& r : rows)
    std::printf("%s %s %s threads=%d %.2f ms p50=%.2f p90=%.2f gflops=%.1f peak=%.0f%%\n",
                r.component ? "COMPONENT" : "AITS", r.pipeline.c_str(), r.config.c_str(), r.threads, r.mean, r.p50,
                r.p90, r.gflop / (r.mean * 1e-3), 100.0 * r.gflop / (r.mean * 1e-3) / r.fma);
  return 0;
}

int main(int argc, char** argv) {
  try {
    return run(argc, argv);  // unwinds on an error, so --paper random's temporary model is removed
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_aits: %s\n", e.what());
    return 1;
  }
}
