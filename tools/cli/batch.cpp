// tools/cli/batch.cpp - `bpc batch JOBS.json`: many generations in one process with one Context (issue #5:
// the results driver tools/bpc_ref/results.py writes its job files for this).
//
//   bpc batch jobs.json --out-dir OUT [--model DIR] [--report report.json]
//
// Job file: a JSON list of jobs, or {"defaults": {...}, "jobs": [...]} where every job is merged over
// "defaults". A job (every key but "text" optional):
//   text       the prompt
//   frames     frames to generate (default: the control reference's length, else 120)
//   seed       noise seed (default 0)
//   sampler    "lcm" | "ddim" | "flow" (default "lcm"); steps, guidance: default = the model's
//   late_guidance, late_guidance_t, autoguidance  flow only: as `bpc generate --late-guidance / --late-guidance-t /
//              --autoguidance` (default: the model's)
//   control    path to an UNNORMALISED features .npy [T, D] (the cache layout): its phase controls the
//              generation (edited by "edits" in the control edit mode). Relative paths are relative to the job
//              file's folder.
//   edits      list of edit strings ("right_arm.A*=1.5", docs/pipeline.md): applied to the generated motion
//              (edit_mode kinematic) or, edit_mode control, to the phase (the control's, or without "control" the
//              phase of the motion generated from the same text and seed), as `bpc generate --edit`
//   edit_mode  "kinematic" (default: the edits change the generated motion's parts in joint space,
//              bpc::edit_motion) or "control" (the edited phase controls the generation, as above)
//   strength   ControlNet residual scale (default: the model's)
//   reconstruct  path to a features .npy: instead of generating, VAE-encode it (posterior mean) and decode
//              at its length (the "VAE reconstruction" row); text and sampler keys are ignored
//   out        output file name inside --out-dir (default job_NNNNN.npy): float32 [T, D] UNNORMALISED
//              features, .npy v1.0 '<f4' C order
//   phase_out  true or a file name: the phase extractor's A, F, S, B [T, parts, K] of the output as an .npz
//              (default name: out with _phase.npz)
// A failing job is reported on stderr as "job I: error: ..." and the run goes on; the exit status is 1 when
// any job failed or the job file / model cannot be read, 2 for a usage error.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <set>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <zlib.h>

#include "bpc/core/config.hpp"
#include "bpc/core/io.hpp"
#include "bpc/core/npz.hpp"
#include "bpc/core/weights.hpp"
#include "bpc/model/vae.hpp"
#include "bpc/pipeline.hpp"
#include "outputs.hpp"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace bpc_cli {

namespace {

// ---- .npy / .npz writers (float32, C order) -------------------------------------------------------------
std::string npy_bytes(const float* data, const std::vector<std::int64_t>& shape) {
  std::string dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (";
  std::int64_t n = 1;
  for (size_t i = 0; i < shape.size(); ++i) {
    dict += std::to_string(shape[i]) + (shape.size() == 1 || i + 1 < shape.size() ? ", " : "");
    n *= shape[i];
  }
  dict += "), }";
  // magic (6) + version (2) + header length (2) + dict + padding + '\n': a multiple of 64 bytes (numpy's rule)
  size_t total = 10 + dict.size() + 1;
  dict.append((64 - total % 64) % 64, ' ');
  dict += '\n';
  std::string out("\x93NUMPY\x01\x00", 8);
  const std::uint16_t hl = static_cast<std::uint16_t>(dict.size());
  out += static_cast<char>(hl & 0xff);
  out += static_cast<char>(hl >> 8);
  out += dict;
  out.append(reinterpret_cast<const char*>(data), static_cast<size_t>(n) * 4);
  return out;
}

void put16(std::string& s, std::uint32_t v) {
  s += static_cast<char>(v & 0xff);
  s += static_cast<char>((v >> 8) & 0xff);
}
void put32(std::string& s, std::uint32_t v) {
  put16(s, v & 0xffff);
  put16(s, v >> 16);
}

/// An uncompressed zip of .npy entries (what numpy.savez writes; np.load reads it).
std::string npz_bytes(const std::vector<std::pair<std::string, std::string>>& entries) {
  std::string out, central;
  for (const auto& [name0, data] : entries) {
    const std::string name = name0 + ".npy";
    const std::uint32_t crc = static_cast<std::uint32_t>(
        crc32(crc32(0L, Z_NULL, 0), reinterpret_cast<const Bytef*>(data.data()), static_cast<uInt>(data.size())));
    const std::uint32_t off = static_cast<std::uint32_t>(out.size()), sz = static_cast<std::uint32_t>(data.size());
    // local file header
    put32(out, 0x04034b50); put16(out, 20); put16(out, 0); put16(out, 0);  // version, flags, stored
    put16(out, 0); put16(out, 0x21);                                          // time, date (1980-01-01)
    put32(out, crc); put32(out, sz); put32(out, sz);
    put16(out, static_cast<std::uint32_t>(name.size())); put16(out, 0);
    out += name;
    out += data;
    // central directory entry
    put32(central, 0x02014b50); put16(central, 20); put16(central, 20); put16(central, 0); put16(central, 0);
    put16(central, 0); put16(central, 0x21);
    put32(central, crc); put32(central, sz); put32(central, sz);
    put16(central, static_cast<std::uint32_t>(name.size())); put16(central, 0); put16(central, 0);
    put16(central, 0); put16(central, 0); put32(central, 0); put32(central, off);
    central += name;
  }
  const std::uint32_t cd_off = static_cast<std::uint32_t>(out.size()), cd_size = static_cast<std::uint32_t>(central.size());
  out += central;
  put32(out, 0x06054b50); put16(out, 0); put16(out, 0);
  put16(out, static_cast<std::uint32_t>(entries.size())); put16(out, static_cast<std::uint32_t>(entries.size()));
  put32(out, cd_size); put32(out, cd_off); put16(out, 0);
  return out;
}

// ---- jobs -----------------------------------------------------------------------------------------------
const std::vector<std::string> kKeys = {"text", "frames", "seed", "sampler", "steps", "guidance", "late_guidance",
                                        "late_guidance_t", "autoguidance", "control", "edits", "edit_mode",
                                        "strength", "reconstruct", "out", "phase_out"};

std::string resolve(const fs::path& base, const std::string& p) {
  const fs::path q(p);
  return q.is_absolute() ? p : (base / q).string();
}

/// The features .npy of a control / reconstruct reference, cached by path (a reference is often reused).
struct RefCache {
  std::string path;
  bpc::Mat features;
  bool has_phase = false;
  bpc::phase::PhaseParams phase;
};

const bpc::Mat& load_ref(RefCache& c, const std::string& path, int n_features) {
  if (c.path == path) return c.features;
  c.path.clear();
  c.has_phase = false;
  const bpc::NpyArray a = bpc::load_npy(path);
  BPC_CHECK(a.shape.size() == 2 && a.shape[1] == n_features, "reference '", path, "': expected features [T, ",
            n_features, "], got shape ", bpc::shape_str(a.shape));
  BPC_CHECK(a.shape[0] >= 1, "reference '", path, "': no frames");
  const std::vector<float> v = a.values<float>();
  c.features = bpc::MatMap(const_cast<float*>(v.data()), a.shape[0], a.shape[1]);
  for (Eigen::Index i = 0; i < c.features.size(); ++i)
    BPC_CHECK(std::isfinite(c.features.data()[i]), "reference '", path, "': non-finite value");
  c.path = path;
  return c.features;
}

struct Batch {
  const bpc::Model& model;
  std::vector<std::string> inputs;  // the model's files and the job file
  bpc::Context ctx;
  bpc::model::MotionVAE vae;  // built on the first reconstruct job (the Model keeps its own private)
  bpc::model::MotionVAE::Workspace vae_ws;
  bool have_vae = false;
  RefCache ref;
  std::set<std::string> unknown_words;
  explicit Batch(const bpc::Model& m) : model(m), ctx(m) {}

  const bpc::model::MotionVAE& get_vae() {
    if (!have_vae) {
      for (const auto& c : model.components())
        if (c.name == "vae") {
          vae = bpc::model::MotionVAE(bpc::Config::parse(c.config_json, "model.json: components.vae.config"),
                                      bpc::WeightMap::load((fs::path(model.dir()) / c.file).string()));
          have_vae = true;
        }
      BPC_CHECK(have_vae, "the model has no vae component");
    }
    return vae;
  }

  /// Runs one job; returns the number of frames written.
  int run(const json& job, const fs::path& base, const fs::path& out_dir, int index, std::string& out_name) {
    BPC_CHECK(job.is_object(), "a job must be a JSON object, got ", job.type_name());
    for (auto it = job.begin(); it != job.end(); ++it)
      if (std::find(kKeys.begin(), kKeys.end(), it.key()) == kKeys.end()) {
        std::string known;
        for (const auto& k : kKeys) known += (known.empty() ? "" : " ") + k;
        BPC_CHECK(false, "unknown key '", it.key(), "' (known: ", known, ")");
      }
    auto str = [&](const char* k) -> std::optional<std::string> {
      if (!job.contains(k)) return std::nullopt;
      BPC_CHECK(job[k].is_string(), "'", k, "' must be a string, got ", job[k].dump());
      return job[k].get<std::string>();
    };
    auto num = [&](const char* k) -> std::optional<double> {
      if (!job.contains(k)) return std::nullopt;
      BPC_CHECK(job[k].is_number() && std::isfinite(job[k].get<double>()), "'", k, "' must be a finite number, got ",
                job[k].dump());
      return job[k].get<double>();
    };
    auto integer = [&](const char* k, long long lo, long long hi) -> std::optional<long long> {
      if (!job.contains(k)) return std::nullopt;
      BPC_CHECK(job[k].is_number_integer(), "'", k, "' must be an integer, got ", job[k].dump());
      const bool too_big = job[k].is_number_unsigned() && job[k].get<std::uint64_t>() > static_cast<std::uint64_t>(hi);
      const long long v = too_big ? hi : job[k].get<long long>();
      BPC_CHECK(!too_big && v >= lo && v <= hi, "'", k, "' = ", job[k].dump(), " is outside [", lo, ", ", hi, "]");
      return v;
    };

    char defname[32];
    std::snprintf(defname, sizeof defname, "job_%05d.npy", index);
    out_name = str("out").value_or(defname);
    BPC_CHECK(!out_name.empty() && fs::path(out_name).filename() == fs::path(out_name) && out_name != "." &&
                  out_name != "..",
              "'out' must be a plain file name inside --out-dir, got '", out_name, "'");
    std::optional<std::string> phase_name;
    if (job.contains("phase_out")) {
      const json& po = job["phase_out"];
      BPC_CHECK(po.is_boolean() || po.is_string(), "'phase_out' must be true/false or a file name, got ", po.dump());
      if (po.is_string()) {
        phase_name = po.get<std::string>();
        BPC_CHECK(!phase_name->empty() && fs::path(*phase_name).filename() == fs::path(*phase_name),
                  "'phase_out' must be a plain file name inside --out-dir, got '", *phase_name, "'");
      } else if (po.get<bool>()) {
        const std::string stem = fs::path(out_name).stem().string();
        phase_name = stem + "_phase.npz";
      }
      if (phase_name) BPC_CHECK(model.has_phase_extractor(), "'phase_out' needs a model with a phase extractor");
    }
    std::vector<std::string> job_inputs = inputs;
    for (const char* k : {"control", "reconstruct"})
      if (auto p = str(k)) job_inputs.push_back(resolve(base, *p));
    const std::string out_path = (out_dir / out_name).string();
    bpc_cli::check_output(out_path, job_inputs, "'out'");
    if (phase_name) bpc_cli::check_output((out_dir / *phase_name).string(), job_inputs, "'phase_out'");

    const bpc::Mat* result = nullptr;
    bpc::Mat recon;
    if (auto rec = str("reconstruct")) {
      for (const char* k : {"control", "edits", "edit_mode", "strength"})
        BPC_CHECK(!job.contains(k), "'reconstruct' takes no '", k, "'");
      const std::string path = resolve(base, *rec);
      const bpc::Mat& f = load_ref(ref, path, model.n_features());
      BPC_CHECK(f.rows() <= model.max_frames(), "reference '", path, "' has ", f.rows(), " frames, the VAE takes at most ",
                model.max_frames());
      const auto& v = get_vae();
      bpc::Mat mu, logvar, out;
      v.encode(model.normalise(f), mu, logvar, vae_ws);
      v.decode(mu, f.rows(), out, vae_ws);
      recon = model.denormalise(out);
      result = &recon;
    } else {
      const auto text = str("text");
      BPC_CHECK(text.has_value(), "missing 'text'");
      bpc::GenerateParams p;
      p.text = *text;
      if (job.contains("seed")) {
        const json& sj = job["seed"];
        BPC_CHECK(sj.is_number_unsigned() || (sj.is_number_integer() && sj.get<long long>() >= 0),
                  "'seed' must be an integer in [0, 2^64), got ", sj.dump());
        p.seed = sj.get<std::uint64_t>();
      }
      if (auto s = str("sampler")) p.sampler = bpc::sampler_kind_from_string(*s);
      if (auto s = integer("steps", 1, 100000)) p.steps = static_cast<int>(*s);
      if (auto g = num("guidance")) p.guidance = *g;
      if (auto g = num("late_guidance")) p.late_guidance = *g;
      if (auto g = num("late_guidance_t")) p.late_guidance_t = *g;
      if (auto g = num("autoguidance")) p.autoguidance = *g;
      std::optional<int> frames;
      if (auto f = integer("frames", -1000000000LL, 1000000000LL)) frames = static_cast<int>(*f);
      std::vector<std::string> edits;
      if (job.contains("edits")) {
        BPC_CHECK(job["edits"].is_array(), "'edits' must be a list of strings, got ", job["edits"].dump());
        for (const auto& e : job["edits"]) {
          BPC_CHECK(e.is_string(), "'edits' must be a list of strings, got ", e.dump());
          edits.push_back(e.get<std::string>());
        }
        for (const auto& e : edits) (void)bpc::phase::parse_edit(e);  // grammar errors before any work
      }
      const auto control = str("control");
      bool kinematic = true;
      if (auto m = str("edit_mode")) {
        BPC_CHECK(*m == "kinematic" || *m == "control", "'edit_mode' must be \"kinematic\" or \"control\", got '", *m, "'");
        kinematic = *m == "kinematic";
      }
      if (auto s = num("strength")) {
        BPC_CHECK(control || (!edits.empty() && !kinematic), "'strength' needs 'control' or 'edits' with edit_mode control");
        p.strength = *s;
      }
      std::vector<bpc::phase::PhaseEdit> kinematic_edits;
      if (kinematic) {
        for (const auto& e : edits) kinematic_edits.push_back(bpc::phase::parse_edit(e));
        edits.clear();  // the phase (if any) stays as extracted; the edits act on the generated motion
      }
      std::vector<std::string> unknown;
      p.embedding = ctx.embed(p.text, &unknown);
      unknown_words.insert(unknown.begin(), unknown.end());
      if (control) {
        const std::string path = resolve(base, *control);
        const bpc::Mat& f = load_ref(ref, path, model.n_features());
        const int t_ref = static_cast<int>(f.rows());
        if (!frames) frames = t_ref;
        BPC_CHECK(*frames == t_ref, "'frames' ", *frames, " differs from the control reference's ", t_ref, " frames");
        if (!ref.has_phase) {
          ref.phase = ctx.extract_phase(model.normalise(f));
          ref.has_phase = true;
        }
        p.n_frames = *frames;
        p.control = model.apply_edits(ref.phase, edits);
      } else {
        p.n_frames = frames.value_or(120);
        if (!edits.empty()) {
          model.validate(p);
          ctx.generate_features(p);
          const bpc::phase::PhaseParams ph = ctx.extract_phase();
          p.control = model.apply_edits(ph, edits);
        }
      }
      result = &ctx.generate_features(p).features;
      if (!kinematic_edits.empty()) result = &ctx.edit_last(kinematic_edits).features;
    }

    const bpc::Mat& f = *result;
    // Both outputs are complete temporary files before either replaces its target.
    bpc::AtomicFile out_file(out_path, "job output");
    out_file.write(npy_bytes(f.data(), {f.rows(), f.cols()}));
    std::optional<bpc::AtomicFile> phase_file;
    if (phase_name) {
      const bpc::phase::PhaseParams ph = ctx.extract_phase(model.normalise(f));
      const std::vector<std::int64_t> shape = {ph.n_frames(), ph.n_parts, ph.n_channels};
      phase_file.emplace((out_dir / *phase_name).string(), "job phase output");
      phase_file->write(npz_bytes({{"A", npy_bytes(ph.A.data(), shape)},
                                   {"F", npy_bytes(ph.F.data(), shape)},
                                   {"S", npy_bytes(ph.S.data(), shape)},
                                   {"B", npy_bytes(ph.B.data(), shape)}}));
    }
    out_file.commit();
    if (phase_file) phase_file->commit();
    return static_cast<int>(f.rows());
  }
};

}  // namespace

const char* kBatchUsage =
    "usage: bpc batch JOBS.json --out-dir DIR [--model DIR] [--report REPORT.json]\n"
    "  Runs every job of JOBS.json (a list, or {\"defaults\": {...}, \"jobs\": [...]}) in one process and writes\n"
    "  each result to DIR as float32 [T, D] unnormalised features (.npy). Job keys: text, frames, seed, sampler,\n"
    "  steps, guidance, late_guidance, late_guidance_t, autoguidance (flow), control (features .npy), edits (list),\n"
    "  edit_mode (kinematic | control), strength,\n"
    "  reconstruct (features .npy), out,\n"
    "  phase_out (true or NAME.npz: A F S B [T, parts, K] of the output). A failed job is reported as\n"
    "  'job I: error: ...' and the others still run; exit status 1 when any job failed.\n";

/// `bpc batch ...` (argv[1] == "batch"). `model_dir_fn` resolves --model / $BPC_MODEL / the default.
int cmd_batch(int argc, char** argv, std::string (*model_dir_fn)(const std::string*)) {
  std::optional<std::string> jobs_path, out_dir, model_arg, report;
  for (int i = 2; i < argc; ++i) {
    const std::string s = argv[i];
    auto value = [&](std::optional<std::string>& dst) {
      if (i + 1 >= argc) throw std::invalid_argument("missing value for " + s);
      if (dst) throw std::invalid_argument(s + " given twice");
      dst = argv[++i];
    };
    if (s == "--out-dir") value(out_dir);
    else if (s == "--model") value(model_arg);
    else if (s == "--report") value(report);
    else if (s.size() > 1 && s[0] == '-') throw std::invalid_argument("unknown option '" + s + "' for 'bpc batch'");
    else if (jobs_path) throw std::invalid_argument("unexpected argument '" + s + "' (batch takes one job file)");
    else jobs_path = s;
  }
  if (!jobs_path) throw std::invalid_argument("batch needs a job file (bpc batch JOBS.json --out-dir DIR)");
  if (!out_dir) throw std::invalid_argument("batch needs --out-dir DIR");

  json doc;
  {
    const std::string text = bpc::read_regular_file(*jobs_path, bpc::kMaxJsonFileBytes, "job file '" + *jobs_path + "'");
    try {
      doc = json::parse(text);
    } catch (const json::exception& e) {
      bpc::fail("job file '", *jobs_path, "': invalid JSON: ", e.what());
    }
  }
  json defaults = json::object(), jobs;
  if (doc.is_array()) {
    jobs = doc;
  } else {
    BPC_CHECK(doc.is_object() && doc.contains("jobs") && doc["jobs"].is_array(), "job file '", *jobs_path,
              "': expected a list of jobs or an object with a \"jobs\" list");
    for (auto it = doc.begin(); it != doc.end(); ++it)
      BPC_CHECK(it.key() == "jobs" || it.key() == "defaults", "job file '", *jobs_path, "': unknown key '", it.key(),
                "' (jobs, defaults)");
    jobs = doc["jobs"];
    if (doc.contains("defaults")) {
      defaults = doc["defaults"];
      BPC_CHECK(defaults.is_object(), "job file '", *jobs_path, "': \"defaults\" must be an object");
    }
  }
  std::error_code ec;
  fs::create_directories(*out_dir, ec);
  BPC_CHECK(fs::is_directory(*out_dir), "--out-dir '", *out_dir, "' is not a directory and cannot be created");
  const fs::path base = fs::path(*jobs_path).parent_path();

  // The inputs no output may replace: the model's files and the job file (and each job's own references,
  // Batch::run). A job may write what a later job reads (a reference generated in the same run).
  const std::string mdir = model_dir_fn(model_arg ? &*model_arg : nullptr);
  std::vector<std::string> inputs = bpc_cli::model_files(mdir);
  inputs.push_back(*jobs_path);
  if (report) bpc_cli::check_output(*report, inputs, "--report");

  const auto t_load = std::chrono::steady_clock::now();
  const bpc::Model model = bpc::Model::load(mdir);
  Batch b(model);
  b.inputs = std::move(inputs);
  const auto t0 = std::chrono::steady_clock::now();
  json rep = json::array();
  int failed = 0;
  long long frames_total = 0;
  for (size_t i = 0; i < jobs.size(); ++i) {
    json job = defaults;
    if (jobs[i].is_object()) job.update(jobs[i]);
    else job = jobs[i];
    const auto ts = std::chrono::steady_clock::now();
    json r = {{"index", i}};
    std::string out_name;
    try {
      const int n = b.run(job, base, *out_dir, static_cast<int>(i), out_name);
      frames_total += n;
      r["out"] = out_name;
      r["frames"] = n;
      r["ok"] = true;
    } catch (const std::exception& e) {  // bpc::Error, json type errors
      std::fprintf(stderr, "job %zu: error: %s\n", i, e.what());
      r["ok"] = false;
      r["error"] = e.what();
      ++failed;
    }
    r["ms"] = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - ts).count();
    rep.push_back(r);
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double load_s = std::chrono::duration<double>(t0 - t_load).count();
  std::fprintf(stderr, "batch: %zu jobs, %zu ok, %d failed, %lld frames, %.2f s (%.2f ms/job; model load %.2f s)\n",
               jobs.size(), jobs.size() - failed, failed, frames_total, wall,
               jobs.empty() ? 0.0 : 1000.0 * wall / jobs.size(), load_s);
  if (!b.unknown_words.empty()) {
    std::string list;
    for (const auto& w : b.unknown_words) list += (list.empty() ? "" : ", ") + w;
    std::fprintf(stderr, "batch: warning: words not in the model's vocabulary (embedded as <unk>): %s\n", list.c_str());
  }
  if (report) {
    json j = {{"jobs", rep}, {"n_jobs", jobs.size()}, {"failed", failed}, {"wall_s", wall}, {"load_s", load_s},
              {"model", model.dir()}};
    bpc::write_file_atomic(*report, j.dump(1) + "\n", "report");
  }
  return failed ? 1 : 0;
}

}  // namespace bpc_cli
