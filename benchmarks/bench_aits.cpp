// bench_aits - AITS (average inference time per sentence, MLD / MotionLCM Table 1) of the bpc pipeline.
//
// AITS here = the time from a given text EMBEDDING to the normalised motion features: sampling (every
// denoiser / ControlNet call) + latent un-normalisation + VAE decode, as MLD and MotionLCM define it. Text
// encoding is NOT included (the embedding is passed in, as MotionLCM's AITS excludes CLIP). The `+control`
// pipelines also time the phase extraction of the reference motion (5 body-part PAEs, window 41), the phase
// manifold and the phase encoder (control embedding). Kinematics (joints, rotations) are not included.
//
//   ./build-bench/bench_aits --paper build-bench/paper_model --shipped data/model --threads 1,2 --reps 20
//
// Per pipeline / config / thread count: mean, p50, p90 over --reps runs after --warmup runs; from one extra
// run, the heap peak (model weights + workspaces + temporaries: a malloc counter compiled into this binary),
// how much of it that run added above the heap in use before it, and its number of heap allocations;
// achieved GFLOP/s (analytic FLOP count of the matrix products from the model's config) against Eigen's
// sgemm rate measured in the same run; and the largest difference between thread counts of the output. Then one line per row, exactly:
//   AITS <pipeline> <config> threads=<n> <ms> ms
#include <malloc.h>
#include <sys/resource.h>

#include <Eigen/Core>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "bpc/pipeline.hpp"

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

struct Row {
  std::string pipeline, config;
  int threads = 1;
  double mean = 0, p50 = 0, p90 = 0, gflop = 0, peak_mb = 0, extra_mb = 0, allocs = 0, sgemm = 0;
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

void usage() {
  std::puts(
      "bench_aits [--paper DIR] [--shipped DIR] [--threads 1,2] [--reps 20] [--warmup 3] [--frames 196]\n"
      "           [--pipelines lcm1,lcm1+control,ddim50,flow,flow+control] [--reps-long 5] [--sgemm-seconds 1]\n"
      "  --pipelines also takes `phase` (phase extraction + manifold alone; a component, not an AITS row).\n"
      "  --reps-long: repetitions for the long pipelines (ddim50, flow, flow+control); an empty DIR skips a config.");
}

}  // namespace

int main(int argc, char** argv) {
  std::string paper_dir = "build-bench/paper_model", shipped_dir = "data/model";
  std::vector<int> threads = {1, 2};
  std::vector<std::string> pipelines = {"lcm1", "lcm1+control", "ddim50", "flow", "flow+control"};
  int reps = 20, reps_long = 5, warmup = 3, frames = 196;
  double sgemm_seconds = 1.0;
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
    else {
      usage();
      return a == "--help" || a == "-h" ? 0 : 2;
    }
  }

  std::vector<Row> rows;
  std::vector<std::pair<int, double>> sgemm;
  // Output of the last run per pipeline/config at the first thread count: results must not depend on the
  // thread count beyond float rounding.
  std::vector<std::pair<std::string, bpc::Mat>> first_out;
  std::vector<std::string> checks;
  for (int nt : threads) {
    double mt = 0;
    const double r = sgemm_rate(nt, sgemm_seconds, &mt);
    sgemm.emplace_back(nt, r);
    std::printf("sgemm (Eigen, best of 196x256x1024 / 196x1024x256 / 256x256x768) threads=%d: %.1f GFLOP/s "
                "(%d independent single-threaded products at once; Eigen's own %d-thread GEMM: %.1f)\n",
                nt, r, nt, nt, mt);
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
    for (int nt : threads) {
#ifdef _OPENMP
      omp_set_num_threads(nt);
#endif
      bpc::Context ctx(model);
      bpc::Mat emb(1, model.text_dim());
      {
        bpc::Rng rng(123);
        rng.normal(emb.data(), static_cast<size_t>(emb.size()));
        emb *= 0.5f;
      }
      // Reference motion for the control pipelines (untimed): an LCM generation.
      bpc::Mat ref;
      if (model.has_sampler(bpc::SamplerKind::LCM)) {
        bpc::GenerateParams g;
        g.embedding = emb;
        g.n_frames = T;
        g.seed = 99;
        g.sampler = bpc::SamplerKind::LCM;
        ref = ctx.generate_features(g).features_norm;
      }
      for (const std::string& pl : pipelines) {
        bpc::GenerateParams p;
        p.embedding = emb;
        p.n_frames = T;
        p.seed = 7;
        bool control = false;
        double flops = 0;
        const json* dj = nullptr;
        const json* cj = nullptr;
        if (pl == "lcm1" || pl == "lcm1+control") {
          p.sampler = bpc::SamplerKind::LCM;
          p.steps = 1;
          dj = den_lcm;
          cj = cn_lcm;
          control = pl == "lcm1+control";
        } else if (pl == "ddim50") {
          p.sampler = bpc::SamplerKind::DDIM;
          p.steps = 50;
          dj = den_ddpm;
        } else if (pl == "flow" || pl == "flow+control") {
          p.sampler = bpc::SamplerKind::Flow;
          dj = den_flow;
          cj = cn_flow;
          control = pl == "flow+control";
        } else if (pl == "phase") {  // a component, not an AITS row: phase extraction + manifold only
          p.sampler = bpc::SamplerKind::LCM;
          p.steps = 1;
          dj = den_lcm;
          cj = cn_lcm;
        } else {
          std::fprintf(stderr, "bench_aits: unknown pipeline '%s'\n", pl.c_str());
          return 2;
        }
        if (!model.has_sampler(p.sampler) || !dj || (control && (!model.has_control(p.sampler) || !cj || !pe)) ||
            (pl == "phase" && (!pe || ref.size() == 0))) {
          std::printf("  %s %s: the model lacks a component: skipped\n", pl.c_str(), cname.c_str());
          continue;
        }
        const int steps = model.steps_for(p);
        const double guidance = model.guidance_for(p);
        const int calls = steps * (p.sampler != bpc::SamplerKind::LCM && guidance != 1.0 ? 2 : 1);
        flops = calls * Flops::denoiser(*dj, true) + Flops::vae_decode(*vae, T);
        const bool phase_only = pl == "phase";
        if (phase_only) flops = Flops::phase_extract(*pe, T);
        if (control) flops += calls * Flops::controlnet_step(*cj) + Flops::control_embedding(*cj, T) +
                              Flops::phase_extract(*pe, T);
        auto run_once = [&]() {
          if (phase_only) {
            const bpc::phase::PhaseParams ph = ctx.extract_phase(ref);
            p.control = model.manifold(ph);
            return;
          }
          if (control) {
            const bpc::phase::PhaseParams ph = ctx.extract_phase(ref);
            p.control = model.manifold(ph);
          }
          ctx.generate_features(p);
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
        if (!phase_only) {
          const std::string key = pl + " " + cname;
          const bpc::Mat& got = ctx.last().features_norm;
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
        }
        Row r;
        r.pipeline = pl;
        r.config = cname;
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
        rows.push_back(r);
        std::printf("  %-13s %-7s threads=%d  mean %8.2f ms  p50 %8.2f  p90 %8.2f  (%d runs)\n", pl.c_str(),
                    cname.c_str(), nt, r.mean, r.p50, r.p90, n_reps);
        std::fflush(stdout);
      }
    }
  }

  struct rusage ru {};
  getrusage(RUSAGE_SELF, &ru);
  std::printf("\n| pipeline | config | threads | mean ms | p50 ms | p90 ms | GFLOP | GFLOP/s | %% of sgemm | heap peak MB | +MB in run | allocs/run |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const Row& r : rows) {
    const double rate = r.gflop / (r.mean * 1e-3);
    std::printf("| %s | %s | %d | %.2f | %.2f | %.2f | %.3f | %.1f | %.0f %% | %.1f | %.2f | %.0f |\n",
                r.pipeline.c_str(), r.config.c_str(), r.threads, r.mean, r.p50, r.p90, r.gflop, rate,
                100.0 * rate / r.sgemm, r.peak_mb, r.extra_mb, r.allocs);
  }
  std::printf("\nprocess peak RSS (ru_maxrss, all configs loaded in turn): %.1f MB\n",
              static_cast<double>(ru.ru_maxrss) / 1024.0);
  for (const auto& c : checks) std::printf("%s\n", c.c_str());
  for (const auto& s : sgemm)
    std::printf("SGEMM threads=%d %.1f GFLOP/s (aggregate of %d single-threaded Eigen products)\n", s.first,
                s.second, s.first);
  for (const Row& r : rows)
    std::printf("AITS %s %s threads=%d %.1f ms\n", r.pipeline.c_str(), r.config.c_str(), r.threads, r.mean);
  return 0;
}
