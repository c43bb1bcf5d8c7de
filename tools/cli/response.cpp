// tools/cli/response.cpp - `bpc response`: how well a phase edit was followed (issue #10; the measures are
// bpc/phase/response.hpp, docs/pipeline.md "Response of an edit"; the command is in docs/api.md).
//
//   bpc response --text "a person waves with the right hand" --edit right_arm.A*=1.5 [--json resp.json]
//
// Generates the text's motion (the unedited one), extracts its phase, applies the edits (the commanded
// phase); the edited motion is the unedited one with the edits applied to its parts (kinematic mode, the
// default: bpc::edit_motion) or, --edit-mode control, generated again with the same text and seed under the
// commanded phase as control;
// extracts the edited motion's phase and prints, per body part, the commanded against the realized response:
// extractor A ratio, advance-rate ratio and S shift (closed loop), and the model-free amplitude ratio,
// dominant-frequency ratio, cross-correlation lag and locality.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "bpc/phase/response.hpp"
#include "bpc/pipeline.hpp"
#include "bpc/skeleton/skeleton.hpp"
#include "cli_common.hpp"

namespace bpc_cli {

namespace {

const char* kResponseUsage =
    "usage: bpc response --text TEXT --edit EDIT [--edit EDIT]... [options]\n"
    "\n"
    "Generates the text's motion and its edited version: the edits applied to the motion's parts (kinematic\n"
    "edit mode, the default, as bpc generate --edit), or with --edit-mode control the motion generated again\n"
    "with the same text and seed under the edited phase as control; then prints per body part how well the\n"
    "edits were followed (commanded = the edited phase of the unedited motion):\n"
    "  extractor (closed loop): commanded vs realized A ratio (mean A over frames and channels), phase-advance\n"
    "    rate ratio (strongest channel; follows F edits) and S shift (cycles, circular mean over channels);\n"
    "  model-free (joint positions, root-relative, heading frame): amplitude ratio (std of the part's joints),\n"
    "    dominant-frequency ratio (end effector, >= 0.2 Hz), lag (cycles, cross-correlation of the end\n"
    "    effector, positive = the edited part runs ahead), change (RMS position difference, m) and locality\n"
    "    (a non-edited part's change / the edited parts' change; 0 = perfectly local).\n"
    "Ratios are edited / unedited; '-' marks a measure that is undefined (e.g. a motionless part).\n"
    "\n"
    "options:\n"
    "  --text TEXT      the prompt (required)\n"
    "  --edit EDIT      a phase edit, repeatable (required): part.K[.channel](*=|+=)value[@start:end[:blend]],\n"
    "                   e.g. right_arm.A*=1.5, legs.F*=0.5, right_arm.S+=0.25 (docs/pipeline.md)\n"
    "  --frames N       frames to generate (default 120)\n"
    "  --seed N         noise seed of both generations (default 0)\n"
    "  --sampler S      lcm | ddim | flow (default lcm)\n"
    "  --steps N        sampler steps (default: the model's)\n"
    "  --guidance X     guidance (default: the model's)\n"
    "  --edit-mode M    kinematic (default) or control (bpc generate --help)\n"
    "  --strength X     ControlNet strength of the edited generation (default: the model's; control mode)\n"
    "  --json OUT.json  also writes every measure (and the raw unedited values) as JSON\n"
    "  --model DIR      model directory (default: $BPC_MODEL, else the built-in data/model)\n"
    "  -h, --help       this help\n"
    "\n"
    "Exit status: 0 success, 1 runtime error (model, unknown body part, bad edit), 2 usage error.\n";

struct ResponseArgs {
  std::map<std::string, std::string> single;
  std::vector<std::string> edits;
};

ResponseArgs parse_response_args(int argc, char** argv) {
  static const char* kValued[] = {"--text", "--edit", "--frames", "--seed", "--sampler", "--steps",
                                  "--guidance", "--strength", "--json", "--model", "--edit-mode"};
  ResponseArgs a;
  for (int i = 2; i < argc; ++i) {
    const std::string s = argv[i];
    bool known = false;
    for (const char* k : kValued) known = known || s == k;
    if (!known) {
      if (s.size() > 1 && s[0] == '-') usage_error("unknown option '" + s + "' for 'bpc response'");
      usage_error("unexpected argument '" + s + "' (response takes options only)");
    }
    if (i + 1 >= argc) usage_error("missing value for " + s);
    const std::string v = argv[++i];
    if (s == "--edit") {
      a.edits.push_back(v);
    } else if (!a.single.emplace(s, v).second) {
      usage_error(s + " given twice");
    }
  }
  if (!a.single.count("--text")) usage_error("response needs --text TEXT");
  if (a.edits.empty()) usage_error("response needs at least one --edit EDIT (e.g. --edit right_arm.A*=1.5)");
  return a;
}

// A number for the table: fixed `digits`, '-' when undefined.
std::string num(double x, int digits = 3, bool sign = false) {
  if (!std::isfinite(x)) return "-";
  char buf[48];
  std::snprintf(buf, sizeof buf, sign ? "%+.*f" : "%.*f", digits, x);
  return buf;
}

// JSON number, null when undefined (nlohmann writes NaN as null too; this makes it explicit).
nlohmann::json jnum(double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr); }

nlohmann::json part_json(const bpc::phase::PartResponse& r) {
  return {{"edited", r.edited},
          {"extractor",
           {{"A", {{"unedited", jnum(r.a_unedited)}, {"commanded_ratio", jnum(r.a_commanded)},
                   {"realized_ratio", jnum(r.a_realized)}}},
            {"advance_rate", {{"channel", r.channel}, {"unedited_hz", jnum(r.rate_unedited)},
                              {"commanded_ratio", jnum(r.rate_commanded)}, {"realized_ratio", jnum(r.rate_realized)}}},
            {"S", {{"commanded_shift", jnum(r.shift_commanded)}, {"realized_shift", jnum(r.shift_realized)}}}}},
          {"model_free",
           {{"amplitude", {{"unedited_m", jnum(r.amplitude_unedited)}, {"ratio", jnum(r.amplitude_ratio)}}},
            {"frequency", {{"unedited_hz", jnum(r.frequency_unedited)}, {"ratio", jnum(r.frequency_ratio)}}},
            {"lag_cycles", jnum(r.lag)},
            {"change_m", jnum(r.change)},
            {"locality", jnum(r.locality)}}}};
}

// One line per edit: what it commanded and what the edited parts did, in the measures that edit targets.
void print_edit_summary(const bpc::phase::PhaseEdit& e, const std::vector<int>& parts,
                        const std::vector<bpc::phase::PartResponse>& rows) {
  std::printf("edit %s:", e.to_string().c_str());
  for (size_t i = 0; i < parts.size(); ++i) {
    const auto& r = rows[parts[i]];
    std::printf("%s %s ", i ? ";" : "", r.part.c_str());
    if (e.kind == 'A')
      std::printf("A x%s (commanded x%s), amplitude x%s", num(r.a_realized).c_str(), num(r.a_commanded).c_str(),
                  num(r.amplitude_ratio).c_str());
    else if (e.kind == 'F')
      std::printf("advance rate x%s (commanded x%s), frequency x%s", num(r.rate_realized).c_str(),
                  num(r.rate_commanded).c_str(), num(r.frequency_ratio).c_str());
    else
      std::printf("S %s (commanded %s), lag %s cycles", num(r.shift_realized, 3, true).c_str(),
                  num(r.shift_commanded, 3, true).c_str(), num(r.lag, 3, true).c_str());
  }
  std::printf("\n");
}

}  // namespace

int cmd_response(int argc, char** argv, std::string (*model_dir_fn)(const std::string*)) {
  for (int i = 2; i < argc; ++i)
    if (!std::strcmp(argv[i], "-h") || !std::strcmp(argv[i], "--help")) {
      std::fputs(kResponseUsage, stdout);
      return 0;
    }
  const ResponseArgs a = parse_response_args(argc, argv);
  auto get = [&](const char* k) -> const std::string* {
    auto it = a.single.find(k);
    return it == a.single.end() ? nullptr : &it->second;
  };
  bpc::GenerateParams p;
  p.text = *get("--text");
  if (auto v = get("--frames")) p.n_frames = static_cast<int>(parse_int("--frames", *v, -1000000000LL, 1000000000LL));
  if (auto v = get("--seed")) p.seed = parse_seed(*v);
  if (auto v = get("--sampler")) p.sampler = parse_sampler(*v);
  if (auto v = get("--steps")) p.steps = static_cast<int>(parse_int("--steps", *v, 1, 100000));
  if (auto v = get("--guidance")) p.guidance = parse_double("--guidance", *v);
  const std::optional<double> strength =
      get("--strength") ? std::optional<double>(parse_double("--strength", *get("--strength"))) : std::nullopt;
  bool kinematic = true;  // as bpc generate: the edits change the generated motion's parts
  if (auto v = get("--edit-mode")) {
    if (*v != "kinematic" && *v != "control") usage_error("--edit-mode '" + *v + "': use kinematic or control");
    kinematic = *v == "kinematic";
  }
  if (strength && kinematic) usage_error("--strength applies to --edit-mode control");
  std::vector<bpc::phase::PhaseEdit> edits;
  for (const auto& e : a.edits) edits.push_back(bpc::phase::parse_edit(e));  // unknown part etc.: bpc::Error

  const bpc::Model model = bpc::Model::load(model_dir_fn(get("--model")));
  BPC_CHECK(model.has_phase_extractor(), "the model '", model.dir(), "' has no phase extractor (bpc response needs it)");
  std::vector<int> edited_parts;
  for (const auto& e : edits)
    for (int q : model.body_parts().resolve(e.part))
      if (std::find(edited_parts.begin(), edited_parts.end(), q) == edited_parts.end()) edited_parts.push_back(q);
  bpc::Context ctx(model);
  p.embedding = bpc_cli::embed_reporting(ctx, p.text);

  const bpc::Motion unedited = ctx.generate(p);  // a copy: the context's last() is overwritten next
  const bpc::phase::PhaseParams ph_unedited = ctx.extract_phase(unedited.features_norm);
  const bpc::phase::PhaseParams ph_commanded = model.edit_params(ph_unedited, edits);
  bpc::Motion edited;
  if (kinematic) {
    edited = bpc::edit_motion(ctx, unedited, edits);
  } else {
    p.control = model.manifold(ph_commanded);
    p.strength = strength;
    edited = ctx.generate(p);
  }
  const bpc::phase::PhaseParams ph_edited = ctx.extract_phase(edited.features_norm);
  const std::vector<bpc::phase::PartResponse> rows = bpc::phase::measure_response(
      bpc::phase::positions_motion(unedited.positions, unedited.fps),
      bpc::phase::positions_motion(edited.positions, edited.fps), ph_unedited, ph_commanded, ph_edited,
      model.skeleton(), edited_parts);

  std::string edit_list;
  for (const auto& e : a.edits) edit_list += (edit_list.empty() ? "" : " ") + e;
  const int steps = model.steps_for(p);
  std::printf("bpc response: \"%s\", %d frames at %g fps, %s (%d step%s), seed %llu; edits: %s\n", p.text.c_str(),
              p.n_frames, model.fps(), bpc::sampler_kind_name(p.sampler), steps, steps == 1 ? "" : "s",
              static_cast<unsigned long long>(p.seed), edit_list.c_str());
  std::printf("%-15s | %-39s | %s\n", "", "extractor (closed loop)", "model-free (joint positions)");
  std::printf("%-15s | %-11s  %-11s  %-13s | %7s %7s %8s %8s %8s\n", "", "A ratio", "rate ratio", "S shift (cyc)",
              "amp", "freq", "lag", "change", "locality");
  std::printf("%-10s %-4s | %5s %5s  %5s %5s  %6s %6s | %7s %7s %8s %8s %8s\n", "part", "edit", "cmd", "real", "cmd",
              "real", "cmd", "real", "ratio", "ratio", "(cycles)", "(m)", "");
  for (const auto& r : rows)
    std::printf("%-10s %-4s | %5s %5s  %5s %5s  %6s %6s | %7s %7s %8s %8s %8s\n", r.part.c_str(),
                r.edited ? "yes" : "", num(r.a_commanded, 2).c_str(), num(r.a_realized, 2).c_str(),
                num(r.rate_commanded, 2).c_str(), num(r.rate_realized, 2).c_str(),
                num(r.shift_commanded, 2, true).c_str(), num(r.shift_realized, 2, true).c_str(),
                num(r.amplitude_ratio).c_str(), num(r.frequency_ratio).c_str(), num(r.lag, 3, true).c_str(),
                num(r.change, 4).c_str(), num(r.locality).c_str());
  for (const auto& e : edits) print_edit_summary(e, model.body_parts().resolve(e.part), rows);
  double worst = -1;
  const bpc::phase::PartResponse* worst_part = nullptr;
  for (const auto& r : rows)
    if (std::isfinite(r.locality) && r.locality > worst) worst = r.locality, worst_part = &r;
  if (worst_part)
    std::printf("locality: the non-edited parts moved at most %s of the edited parts' change (%s)\n", num(worst).c_str(),
                worst_part->part.c_str());

  if (auto out = get("--json")) {
    nlohmann::json j;
    j["text"] = p.text;
    j["n_frames"] = p.n_frames;
    j["fps"] = model.fps();
    j["seed"] = p.seed;
    j["sampler"] = bpc::sampler_kind_name(p.sampler);
    j["steps"] = steps;
    j["strength"] = jnum(strength.value_or(model.defaults().control_strength));
    j["edits"] = a.edits;
    nlohmann::json names = nlohmann::json::array();
    for (int q : edited_parts) names.push_back(model.body_parts().name(q));
    j["edited_parts"] = names;
    j["units"] = {{"ratio", "edited / unedited"}, {"shift", "cycles"}, {"lag_cycles", "cycles, positive = edited ahead"},
                  {"change_m", "metres"}, {"locality", "change / edited parts' change"}};
    nlohmann::json parts = nlohmann::json::object();
    for (const auto& r : rows) parts[r.part] = part_json(r);
    j["parts"] = parts;
    std::ofstream f(*out, std::ios::trunc);
    BPC_CHECK(f.good(), "cannot open '", *out, "' for writing");
    f << j.dump(1) << "\n";
    BPC_CHECK(f.good(), "writing '", *out, "' failed");
    std::fprintf(stderr, "wrote %s\n", out->c_str());
  }
  return 0;
}

}  // namespace bpc_cli
