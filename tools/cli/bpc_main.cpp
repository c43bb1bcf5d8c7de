// tools/cli/bpc_main.cpp - the `bpc` command-line program (docs/api.md, "Command line").
//
//   bpc generate --text "a person waves with the right hand" --frames 120 --seed 7 --out wave.bvh
//   bpc generate --text "a person walks forward" --out walk.glb          (glTF 2.0: .gltf or .glb)
//   bpc generate --text "..." --control ref.bvh --edit right_arm.A*=1.5 --edit legs.F*=0.5 --out edited.bvh
//   bpc phase ref.bvh [--json] [--plot phase.png|phase.svg [--compare edited.bvh]]
//   bpc render motion.bvh --out strip.png|strip.svg [--compare before.bvh] [--highlight right_arm]
//   bpc inspect [MODEL_DIR]
//   bpc batch JOBS.json --out-dir DIR        (tools/cli/batch.cpp: many jobs in one process)
//   bpc response --text "..." --edit right_arm.A*=1.5   (tools/cli/response.cpp: how well an edit was followed)
//
// Model directory: --model DIR, else $BPC_MODEL_DIR (or $BPC_MODEL), else PREFIX/share/bpc/model next to the
// installed program, else the compile-time BPC_DEFAULT_MODEL_DIR (the source tree's data/model).
// Exit status: 0 success, 1 runtime error (bad file, model, input the model refuses), 2 usage error.
#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <map>
#include <optional>
#include <string>
#include <system_error>
#include <vector>

#include <nlohmann/json.hpp>

#include "bpc/core/io.hpp"
#include "bpc/pipeline.hpp"
#include "bpc/skeleton/bvh.hpp"
#include "bpc/skeleton/gltf.hpp"
#include "bpc/skeleton/render.hpp"
#include "bpc/skeleton/skeleton.hpp"
#include "outputs.hpp"
#include "cli_common.hpp"

#ifndef BPC_DEFAULT_MODEL_DIR
#define BPC_DEFAULT_MODEL_DIR "data/model"
#endif

namespace fs = std::filesystem;

namespace bpc_cli {
extern const char* kBatchUsage;
int cmd_batch(int argc, char** argv, std::string (*model_dir_fn)(const std::string*));
int cmd_response(int argc, char** argv, std::string (*model_dir_fn)(const std::string*));  // response.cpp
}  // namespace bpc_cli

namespace {

const char* kUsage =
    "usage: bpc <command> [options]        (bpc <command> --help: its options, defaults and limits)\n"
    "\n"
    "commands:\n"
    "  generate  Generates a motion from a text (BVH, glTF 2.0 .gltf / .glb, JSON), optionally under the\n"
    "            control of a reference motion's phase, edited per body part.\n"
    "  phase     Prints the phase parameters A F S B of each body part of a BVH file (--plot: over time,\n"
    "            as a PNG or SVG picture).\n"
    "  render    Draws a motion (BVH) as a filmstrip of stick figures (PNG or SVG).\n"
    "  inspect   Lists the model's components, sizes, tensor and parameter counts.\n"
    "  batch     Runs a JSON list of generation jobs in one process, writing .npy features.\n"
    "  response  Generates a text's motion and its edited version and prints how well every body part\n"
    "            followed the edits (extractor and model-free measures, locality).\n"
    "  version   Prints the library version.\n"
    "\n"
    "common options:\n"
    "  --model DIR   model directory (default: $BPC_MODEL_DIR or $BPC_MODEL, else PREFIX/share/bpc/model of an\n"
    "                installed bpc, else " BPC_DEFAULT_MODEL_DIR ")\n"
    "  -h, --help    this help\n"
    "\n"
    "exit status: 0 success, 1 runtime error (files, model, input the model refuses), 2 usage error\n";

const char* kGenerateUsage =
    "usage: bpc generate --text TEXT|--timeline TL [options] --out OUT.bvh|OUT.gltf|OUT.glb [--json OUT.json]\n"
    "                    [--preview OUT.png|OUT.svg]\n"
    "\n"
    "Generates a motion (at least one of --out / --json / --preview). With --control, the phase of the\n"
    "reference BVH controls the generation and --frames defaults to its length. Each --edit then changes\n"
    "the generated motion's body part (kinematic edit mode, the default), or, with --edit-mode control,\n"
    "the phase that controls a new generation (the reference's, or with --edit alone the phase of the\n"
    "motion generated from the same text and seed).\n"
    "\n"
    "  --text TEXT        the prompt: words of the letters a-z (others are ignored), at most the model's\n"
    "                     max words; a word outside the vocabulary is replaced by its nearest vocabulary word\n"
    "                     from the model's word map (WordNet; each mapping printed: 'bpc: mapped jog -> jogs'),\n"
    "                     else generated as <unk> (a warning names it); a text without any known word is refused\n"
    "  --frames N         frames at the model's fps, 1 .. 20000 (default 120, or the control reference's\n"
    "                     length, or a timeline's last start + 5 s); beyond the model's max frames the motion is\n"
    "                     generated window by window, each window inpainted from the end of the previous one\n"
    "  --timeline TL      a text timeline instead of --text: 'TIME:TEXT; TIME:TEXT ...', TIME in frames (100)\n"
    "                     or seconds (5s), the first 0, increasing, e.g. '0:walks forward; 5s:waves with the\n"
    "                     right hand; 8s:runs' (starts rounded to the model's latent token: 4 frames for the\n"
    "                     shipped model)\n"
    "  --overlap T        frames (or seconds: 1.6s) shared by consecutive windows of one text (default 32\n"
    "                     frames; whole latent tokens, at most half a window)\n"
    "  --transition T     length of a timeline's transitions, centred on each start (default 32 frames; an\n"
    "                     even number of tokens; each segment must be at least this long)\n"
    "  --no-inpaint       windowed generation: windows independent, only cross-faded (a baseline)\n"
    "  --inpaint-ramp N   windowed generation: the last N known latent tokens of a window blend into the\n"
    "                     sampler's own (0 = the known latent exactly; default: the model's, per sampler)\n"
    "  --no-split         keep a text with 'then' as one text (default: 'walks forward and then waves' is a\n"
    "                     timeline of its parts, equally long; without --frames 5 s each)\n"
    "  --prefix REF.bvh   continue this motion (Bandai skeleton, centimetres): the result starts with it and goes\n"
    "                     on with --text (or --timeline: its frames count the prefix, segment 0 continues it);\n"
    "                     --frames counts the prefix (default: its length + 120)\n"
    "  --seed N           noise seed, 0 .. 2^64-1 (default 0)\n"
    "  --sampler S        lcm | ddim | flow (default lcm)\n"
    "  --steps N          sampler steps (default: the model's, per sampler); lcm: a count of the model's LCM\n"
    "                     table, ddim: 1 .. the model's training steps, flow: 1 .. a fixed limit (the values\n"
    "                     of the model: below)\n"
    "  --guidance X       lcm: the embedded guidance w; ddim / flow: the CFG scale (1 = no unconditional\n"
    "                     pass); any finite number (default: the model's, per sampler)\n"
    "  --late-guidance X  flow: the CFG scale of the low-noise steps, flow time t <= --late-guidance-t\n"
    "                     (where a motion's fine detail forms, e.g. a wave's oscillation; default: the model's)\n"
    "  --late-guidance-t T  flow: where late guidance starts, 0 .. 1 (0 = off; default: the model's)\n"
    "  --autoguidance W   flow: guide the backbone with the model's weaker guide backbone instead of CFG,\n"
    "                     v = g + W (v - g); >= 0, 0 = off (CFG; default: the model's). Not with --guidance\n"
    "                     or --late-guidance while on (give --autoguidance 0 for those)\n"
    "  --control REF.bvh  a reference motion (Bandai skeleton, centimetres) whose phase controls the result\n"
    "  --edit EDIT        a phase edit (repeatable): part.K[.channel](*=|+=)value[@start:end[:blend]], K in\n"
    "                     A F (scale, *=) or S B (shift, +=); parts: left_up right_up left_low right_low trunk,\n"
    "                     left_arm right_arm left_leg right_leg, arms legs all\n"
    "  --edit-mode M      kinematic (default): the part's joint rotations in the generated motion are scaled\n"
    "                     about their mean (A), retimed (F) or shifted by cycles of the part's own dominant\n"
    "                     frequency (S); every other joint keeps its rotation, the motion its frames; A F S\n"
    "                     on whole parts only (the response is printed on stderr). control: the motion is\n"
    "                     regenerated under the edited phase by the Phase ControlNet (the paper's way: the\n"
    "                     whole body re-synthesised; follows edits weakly with the shipped model, docs/pipeline.md)\n"
    "  --strength X       ControlNet residual scale, finite (default: the model's control strength);\n"
    "                     needs --control or --edit-mode control\n"
    "  --no-foot-lock     the motion exactly as decoded (default: contact feet pinned, the root re-solved on the\n"
    "                     ground plane and the legs' hip / knee / ankle rotations by IK, feet kept above the\n"
    "                     floor; every other rotation untouched)\n"
    "  --out FILE         .bvh (Bandai hierarchy, ZXY Euler) or .gltf / .glb (glTF 2.0: skin + animation,\n"
    "                     metres, Y up); never the --control file\n"
    "  --units cm|m       BVH lengths (default cm, what bpc reads back; m for tools that take metres)\n"
    "  --json FILE        the bpc-motion JSON (joint positions and rotations per frame)\n"
    "  --preview FILE     a filmstrip of the motion, .png or .svg (as bpc render: 8 frames, side view); the\n"
    "                     edited parts highlighted, the unedited motion (--edit alone) or the --control\n"
    "                     reference drawn behind it in grey\n"
    "  --model DIR        model directory (bpc --help)\n";

const char* kPhaseUsage =
    "usage: bpc phase REF.bvh [--json] [--plot OUT.png|OUT.svg [--compare OTHER.bvh]] [--model DIR]\n"
    "\n"
    "Prints the phase parameters A (amplitude), F (Hz), S (cycles), B (offset) of each body part and phase\n"
    "channel of a BVH file (Bandai skeleton, centimetres, any frame rate from 1 to 1000 fps; resampled to the\n"
    "model's fps). Needs a model with a phase extractor.\n"
    "\n"
    "  --json           every frame as JSON on stdout (default: the means over frames as a table)\n"
    "  --plot FILE      also draws A, F and S of every part and channel over time: .png or .svg\n"
    "  --compare OTHER  (with --plot) a second BVH drawn in the same plot in another colour, e.g. the motion\n"
    "                   after an edit\n"
    "  --model DIR      model directory (bpc --help)\n";

const char* kRenderUsage =
    "usage: bpc render MOTION.bvh --out STRIP.png|STRIP.svg [options]\n"
    "\n"
    "Draws a BVH motion (Bandai skeleton, centimetres; e.g. written by bpc generate) as a filmstrip of stick\n"
    "figures: evenly spaced frames side by side, orthographic, the ground plane (y = 0) as a line with a tick\n"
    "every 0.5 m of the floor (the ticks move as the figure travels), the time of each frame below it. The\n"
    "figure's left side is drawn lighter. No Blender or other program is needed.\n"
    "\n"
    "  --out FILE          .png (RGB, deflate) or .svg (SVG 1.1)\n"
    "  --panels N          frames shown, 1 .. 64 (default 8; at most the motion's frames)\n"
    "  --view side|front   side: seen from the figure's right, its initial forward direction pointing right;\n"
    "                      front: facing the figure (default side)\n"
    "  --highlight PART    a body part drawn in orange (repeatable): left_up right_up left_low right_low trunk,\n"
    "                      left_arm right_arm left_leg right_leg, arms legs all\n"
    "  --compare OTHER     a second BVH drawn behind the motion in light grey at the same times (e.g. the motion\n"
    "                      before an edit), placed relative to the first one's root\n"
    "  --title TEXT        a title at the top\n"
    "  --panel-size WxH    pixels per frame, 32 .. 2048 each (default 140x230)\n"
    "  --model DIR         model directory: its skeleton (bpc --help)\n";

const char* kInspectUsage =
    "usage: bpc inspect [MODEL_DIR] [--model DIR]\n"
    "\n"
    "Loads a model directory (verifying every checksum) and prints its name, sizes, samplers and their\n"
    "defaults, the phase model, and every component with its file, bytes, tensors, parameters and config.\n"
    "MODEL_DIR and --model are the same (give one); default: the default model (bpc --help).\n";

const char* kVersionUsage = "usage: bpc version | bpc --version\n\nPrints the library version.\n";

using bpc_cli::parse_double;
using bpc_cli::parse_int;
using bpc_cli::parse_seed;
using bpc_cli::usage_error;
using bpc_cli::UsageError;

struct Args {
  std::string command;
  std::vector<std::string> positional;
  std::map<std::string, std::string> single;  // --flag value
  std::vector<std::string> edits;
  std::vector<std::string> highlights;  // render --highlight
  bool json_flag = false;  // phase --json
  bool no_foot_lock = false;  // generate --no-foot-lock
  bool no_inpaint = false;    // generate --no-inpaint
  bool no_split = false;      // generate --no-split
};

// Flags that take a value, per command; "--json" takes a value for generate only.
bool takes_value(const std::string& cmd, const std::string& flag) {
  static const std::vector<std::string> gen = {"--text", "--frames", "--seed", "--sampler", "--steps", "--guidance",
                                               "--control", "--edit", "--strength", "--out", "--json", "--model",
                                               "--units", "--preview", "--timeline", "--overlap", "--transition", "--prefix",
                                               "--edit-mode", "--late-guidance", "--late-guidance-t",
                                               "--inpaint-ramp", "--autoguidance"};
  static const std::vector<std::string> ren = {"--out", "--panels", "--view", "--highlight", "--compare", "--title",
                                               "--panel-size", "--model"};
  if (cmd == "generate") return std::find(gen.begin(), gen.end(), flag) != gen.end();
  if (cmd == "render") return std::find(ren.begin(), ren.end(), flag) != ren.end();
  if (cmd == "phase") return flag == "--model" || flag == "--plot" || flag == "--compare";
  return flag == "--model";
}
bool known_switch(const std::string& cmd, const std::string& flag) {
  return (cmd == "phase" && flag == "--json") ||
         (cmd == "generate" && (flag == "--no-foot-lock" || flag == "--no-inpaint" || flag == "--no-split"));
}

Args parse_args(int argc, char** argv) {
  Args a;
  if (argc < 2) usage_error("no command given");
  a.command = argv[1];
  if (a.command != "generate" && a.command != "phase" && a.command != "inspect" && a.command != "version" &&
      a.command != "render")
    usage_error("unknown command '" + a.command + "' (generate, phase, render, inspect, batch, response, version)");
  for (int i = 2; i < argc; ++i) {
    const std::string s = argv[i];
    if (s.size() >= 2 && s[0] == '-' && s[1] == '-') {
      if (takes_value(a.command, s)) {
        if (i + 1 >= argc) usage_error("missing value for " + s);
        const std::string v = argv[++i];
        if (s == "--edit") {
          a.edits.push_back(v);
        } else if (s == "--highlight") {
          a.highlights.push_back(v);
        } else {
          if (a.single.count(s)) usage_error(s + " given twice");
          a.single[s] = v;
        }
      } else if (known_switch(a.command, s)) {
        (s == "--no-foot-lock" ? a.no_foot_lock : s == "--no-inpaint" ? a.no_inpaint : s == "--no-split" ? a.no_split
                                                                                                    : a.json_flag) = true;
      } else {
        usage_error("unknown option '" + s + "' for 'bpc " + a.command + "'");
      }
    } else if (s.size() >= 2 && s[0] == '-' && !(s[1] >= '0' && s[1] <= '9')) {
      usage_error("unknown option '" + s + "' for 'bpc " + a.command + "'");
    } else {
      a.positional.push_back(s);
    }
  }
  return a;
}

std::string model_dir(const Args& a) {
  if (a.single.count("--model")) return a.single.at("--model");
  return bpc::default_model_dir(BPC_DEFAULT_MODEL_DIR);
}

std::string batch_model_dir(const std::string* arg) {
  Args a;
  if (arg) a.single["--model"] = *arg;
  return model_dir(a);
}

void require_file(const std::string& path, const char* what) {
  std::error_code ec;
  BPC_CHECK(fs::exists(path, ec), what, " '", path, "' not found");
  BPC_CHECK(!fs::is_directory(path, ec), what, " '", path, "' is a directory, not a file");
}

// ---- pictures (bpc render, phase --plot, generate --preview) ------------------------------------------------
enum class ImageFormat { Png, Svg };

// The image format of `flag`'s file name (case-insensitive .png or .svg); a usage error otherwise.
ImageFormat image_format(const std::string& flag, const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".png") return ImageFormat::Png;
  if (ext == ".svg") return ImageFormat::Svg;
  usage_error(flag + " '" + path + "': unknown image format '" + ext + "' (use .png or .svg)");
}

std::string image_bytes(const bpc::render::Canvas& c, ImageFormat f) { return f == ImageFormat::Png ? c.png() : c.svg(); }

// --panel-size WxH
void parse_panel_size(const std::string& v, bpc::render::FilmstripOptions& o) {
  const size_t x = v.find('x');
  if (x == std::string::npos) usage_error("bad value for --panel-size: '" + v + "' (expected WxH, e.g. 140x230)");
  o.panel_width = static_cast<int>(parse_int("--panel-size width", v.substr(0, x), 32, 2048));
  o.panel_height = static_cast<int>(parse_int("--panel-size height", v.substr(x + 1), 32, 2048));
}

// The body parts an edit list touches (for the highlight of generate --preview), in edit order.
std::vector<std::string> edited_parts(const std::vector<bpc::phase::PhaseEdit>& edits) {
  std::vector<std::string> parts;
  for (const auto& e : edits)
    if (std::find(parts.begin(), parts.end(), e.part) == parts.end()) parts.push_back(e.part);
  return parts;
}

int cmd_render(const Args& a) {
  if (a.positional.size() != 1)
    usage_error("render needs exactly one BVH file (bpc render MOTION.bvh --out STRIP.png|STRIP.svg)");
  auto get = [&](const char* k) -> const std::string* {
    auto it = a.single.find(k);
    return it == a.single.end() ? nullptr : &it->second;
  };
  const std::string* out = get("--out");
  if (!out) usage_error("render needs --out STRIP.png|STRIP.svg");
  const ImageFormat format = image_format("--out", *out);
  bpc::render::FilmstripOptions o;
  if (auto v = get("--panels")) o.panels = static_cast<int>(parse_int("--panels", *v, 1, 64));
  if (auto v = get("--view")) {
    if (*v != "side" && *v != "front") usage_error("--view '" + *v + "': use side or front");
    o.view = bpc::render::view_from_string(*v);
  }
  if (auto v = get("--title")) o.title = *v;
  if (auto v = get("--panel-size")) parse_panel_size(*v, o);
  const std::string bvh = a.positional[0];
  const std::string* compare = get("--compare");
  require_file(bvh, "BVH file");
  if (compare) require_file(*compare, "comparison BVH");
  const std::string mdir = model_dir(a);
  std::vector<std::string> inputs = bpc_cli::model_files(mdir);
  inputs.push_back(bvh);
  if (compare) inputs.push_back(*compare);
  bpc_cli::check_output(*out, inputs, "--out");

  const bpc::Model model = bpc::Model::load(mdir);
  const bpc::skel::Skeleton& sk = model.skeleton();
  o.highlight = bpc::render::part_joints(sk, a.highlights);
  const bpc::render::Poses m = bpc::render::poses_of(bpc::skel::read_bvh_motion(bvh, sk));
  std::optional<bpc::render::Poses> ghost;
  if (compare) ghost = bpc::render::poses_of(bpc::skel::read_bvh_motion(*compare, sk));
  const bpc::render::Canvas c = bpc::render::filmstrip(m, sk, o, ghost ? &*ghost : nullptr);
  bpc::AtomicFile f(*out, "image output");
  f.write(image_bytes(c, format));
  f.commit();
  std::fprintf(stderr, "rendered %d of %d frames (%s view, %d x %d pixels) -> %s\n", std::min(o.panels, m.n_frames),
               m.n_frames, o.view == bpc::render::View::Side ? "side" : "front", c.width(), c.height(), out->c_str());
  return 0;
}

// ---- generate ---------------------------------------------------------------------------------------------
enum class OutFormat { Bvh, Gltf };

// The --out format from the file name's extension (case-insensitive): .bvh, .gltf or .glb.
OutFormat out_format(const std::string& path) {
  if (bpc::skel::gltf_file_kind(path) != bpc::skel::GltfFile::None) return OutFormat::Gltf;
  std::string ext = fs::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".bvh") return OutFormat::Bvh;
  usage_error("--out '" + path + "': unknown format '" + ext + "' (use .bvh, .gltf or .glb)");
}

// A time of a --timeline entry or of --overlap / --transition: frames ("100") or seconds ("5s", "2.5s").
struct FrameTime {
  double value = 0;
  bool seconds = false;
  int frames(double fps) const { return static_cast<int>(std::lround(seconds ? value * fps : value)); }
};

FrameTime parse_frame_time(const std::string& what, const std::string& v) {
  FrameTime t;
  std::string num = v;
  if (!num.empty() && num.back() == 's') t.seconds = true, num.pop_back();
  const bool digits = !num.empty() && std::all_of(num.begin(), num.end(), [&](char ch) {
    return std::isdigit(static_cast<unsigned char>(ch)) || (t.seconds && ch == '.');
  });
  char* end = nullptr;
  t.value = digits ? std::strtod(num.c_str(), &end) : 0;
  if (!digits || end != num.c_str() + num.size() || !std::isfinite(t.value) || t.value > 1e6)
    usage_error(what + ": bad time '" + v + "' (frames: 100, or seconds: 5s, 2.5s)");
  return t;
}

struct TimelineEntry {
  FrameTime start;
  std::string text;
};

// --timeline "0:walks forward; 5s:waves with the right hand; 8s:runs": entries separated by ';', each
// TIME:TEXT (TIME in frames or seconds, increasing, the first 0; TEXT not empty).
std::vector<TimelineEntry> parse_timeline(const std::string& v) {
  auto trim = [](std::string x) {
    const auto b = x.find_first_not_of(" \t\n\r");
    if (b == std::string::npos) return std::string();
    return x.substr(b, x.find_last_not_of(" \t\n\r") - b + 1);
  };
  std::vector<TimelineEntry> out;
  size_t pos = 0;
  for (int i = 0;; ++i) {
    const size_t semi = v.find(';', pos);
    const std::string entry = trim(v.substr(pos, semi == std::string::npos ? std::string::npos : semi - pos));
    const std::string what = "--timeline entry " + std::to_string(i) + " '" + entry + "'";
    if (!entry.empty()) {  // empty entries (a trailing ';') are skipped
      const size_t colon = entry.find(':');
      if (colon == std::string::npos) usage_error(what + ": expected TIME:TEXT (e.g. '0:walks forward; 5s:runs')");
      TimelineEntry e;
      e.start = parse_frame_time(what, trim(entry.substr(0, colon)));
      e.text = trim(entry.substr(colon + 1));
      if (e.text.empty()) usage_error(what + ": empty text");
      out.push_back(std::move(e));
    }
    if (semi == std::string::npos) break;
    pos = semi + 1;
  }
  if (out.empty()) usage_error("--timeline: no entries (expected 'TIME:TEXT; TIME:TEXT ...')");
  return out;
}

int cmd_generate(const Args& a) {
  if (!a.positional.empty()) usage_error("unexpected argument '" + a.positional[0] + "' (generate takes options only)");
  auto get = [&](const char* k) -> const std::string* {
    auto it = a.single.find(k);
    return it == a.single.end() ? nullptr : &it->second;
  };
  if (!get("--text") && !get("--timeline")) usage_error("generate needs --text TEXT or --timeline TIMELINE");
  if (get("--text") && get("--timeline")) usage_error("give --text or --timeline, not both");
  std::vector<TimelineEntry> timeline;
  if (auto v = get("--timeline")) timeline = parse_timeline(*v);
  const std::string* out = get("--out");
  const std::string* json = get("--json");
  const std::string* control = get("--control");
  const std::string* preview = get("--preview");
  if (!out && !json && !preview)
    usage_error("generate needs --out OUT.bvh|OUT.gltf|OUT.glb, --json OUT.json and/or --preview OUT.png|OUT.svg");
  const OutFormat format = out ? out_format(*out) : OutFormat::Bvh;
  const ImageFormat preview_format = preview ? image_format("--preview", *preview) : ImageFormat::Png;
  if (preview && ((out && bpc::same_file(*out, *preview)) || (json && bpc::same_file(*json, *preview))))
    usage_error("--preview '" + *preview + "' names the same file as --out or --json");
  bool metres = false;
  if (const std::string* u = get("--units")) {
    if (*u != "cm" && *u != "m") usage_error("--units '" + *u + "': use cm or m");
    if (!out || format != OutFormat::Bvh) usage_error("--units applies to BVH output (--out FILE.bvh); glTF is in metres");
    metres = *u == "m";
  }
  if (get("--strength") && !control && a.edits.empty()) usage_error("--strength needs --control or --edit");
  // kinematic (default): the edits change the generated motion's joints; control: the motion is regenerated
  // under the edited phase by the Phase ControlNet (the paper's way; weak with the shipped model)
  bool kinematic = true;
  if (const std::string* m = get("--edit-mode")) {
    if (*m != "kinematic" && *m != "control") usage_error("--edit-mode '" + *m + "': use kinematic or control");
    if (a.edits.empty()) usage_error("--edit-mode needs --edit");
    kinematic = *m == "kinematic";
  }
  if (get("--strength") && !control && kinematic) usage_error("--strength applies to --control or --edit-mode control");
  if (out && json && bpc::same_file(*out, *json)) usage_error("--out and --json name the same file '" + *out + "'");

  bpc::GenerateParams p;
  if (auto v = get("--text")) p.text = *v;
  std::optional<FrameTime> overlap, transition;
  if (auto v = get("--overlap")) overlap = parse_frame_time("--overlap", *v);
  if (auto v = get("--transition")) transition = parse_frame_time("--transition", *v);
  // Parse every number before loading the model (usage errors first).
  std::optional<int> frames;
  if (auto v = get("--frames")) frames = static_cast<int>(parse_int("--frames", *v, -1000000000LL, 1000000000LL));
  if (auto v = get("--seed")) p.seed = parse_seed(*v);
  if (auto v = get("--sampler")) p.sampler = bpc_cli::parse_sampler(*v);
  if (auto v = get("--steps")) p.steps = static_cast<int>(parse_int("--steps", *v, 1, 100000));
  if (auto v = get("--guidance")) p.guidance = parse_double("--guidance", *v);
  if (auto v = get("--late-guidance")) p.late_guidance = parse_double("--late-guidance", *v);
  if (auto v = get("--late-guidance-t")) p.late_guidance_t = parse_double("--late-guidance-t", *v);
  if (auto v = get("--autoguidance")) p.autoguidance = parse_double("--autoguidance", *v);
  if (auto v = get("--strength")) p.strength = parse_double("--strength", *v);
  p.foot_lock = !a.no_foot_lock;
  p.inpaint = !a.no_inpaint;
  if (auto v = get("--inpaint-ramp"))
    p.inpaint_ramp = static_cast<int>(parse_int("--inpaint-ramp", *v, 0, bpc::kMaxInpaintRamp));
  std::vector<bpc::phase::PhaseEdit> edits;
  for (const auto& e : a.edits) edits.push_back(bpc::phase::parse_edit(e));  // unknown part etc.: bpc::Error
  if (control) require_file(*control, "control BVH");
  const std::string* prefix = get("--prefix");
  if (prefix) require_file(*prefix, "prefix BVH");
  // "walks forward and then waves": a timeline of the parts, equally long (--no-split: one text)
  std::vector<std::string> then_parts;
  if (timeline.empty() && !a.no_split && !control) then_parts = bpc::split_then(p.text);
  // Every output is checked against every input before the model is loaded and anything is written.
  const std::string mdir = model_dir(a);
  std::vector<std::string> inputs = bpc_cli::model_files(mdir);
  if (control) inputs.push_back(*control);
  if (prefix) inputs.push_back(*prefix);
  if (out) bpc_cli::check_output(*out, inputs, "--out");
  if (json) bpc_cli::check_output(*json, inputs, "--json");
  if (preview) bpc_cli::check_output(*preview, inputs, "--preview");

  const bpc::Model model = bpc::Model::load(mdir);
  std::optional<bpc::render::Poses> ghost;  // --preview: drawn behind the motion
  bpc::Context ctx(model);
  // A prefix is loaded first: a 'then' timeline shares out the frames after it.
  if (prefix) p.prefix = model.load_bvh_features(*prefix);
  if (then_parts.size() > 1) {
    const long long k = static_cast<long long>(then_parts.size()), P = p.prefix.rows();
    const int total = frames.value_or(static_cast<int>(P + k * std::lround(5 * model.fps())));
    std::string shown;
    for (long long i = 0; i < k; ++i) {
      TimelineEntry e;  // segment 0 continues the prefix from frame 0; the others split what follows it
      e.start.value = static_cast<double>(i == 0 ? 0 : P + i * (total - P) / k);
      e.text = then_parts[i];
      shown += (i ? "; " : "") + std::to_string(e.start.frames(model.fps())) + ":" + e.text;
      timeline.push_back(std::move(e));
    }
    frames = total;
    p.text.clear();
    std::fprintf(stderr, "bpc: 'then' splits the text into a timeline: %s (--no-split: one text)\n", shown.c_str());
  }
  if (timeline.empty()) {
    p.embedding = bpc_cli::embed_reporting(ctx, p.text);
  } else {
    for (const auto& e : timeline) {
      bpc::TimelineSegment seg;
      seg.start_frame = e.start.frames(model.fps());
      seg.embedding = bpc_cli::embed_reporting(ctx, e.text);
      seg.text = e.text;
      p.timeline.push_back(std::move(seg));
    }
    for (auto& seg : p.timeline) seg.text.clear();  // the embedding is what generates
  }
  if (overlap) p.overlap_frames = overlap->frames(model.fps());
  if (transition) p.transition_frames = transition->frames(model.fps());
  if (control) {
    const bpc::Mat ref = model.load_bvh_features(*control);
    const int t_ref = static_cast<int>(ref.rows());
    if (!frames) {
      BPC_CHECK(t_ref <= model.max_frames(), "the control reference '", *control, "' has ", t_ref,
                " frames at ", model.fps(), " fps, the model generates at most ", model.max_frames(),
                " (trim the reference)");
      frames = t_ref;
    }
    BPC_CHECK(*frames == t_ref, "--frames ", *frames, " differs from the control reference's ", t_ref,
              " frames (omit --frames to use the reference length)");
    p.n_frames = *frames;
    const bpc::phase::PhaseParams ph = ctx.extract_phase(model.normalise(ref));
    p.control = model.apply_edits(ph, kinematic ? std::vector<bpc::phase::PhaseEdit>{} : edits);
    if (preview) ghost = bpc::render::poses_of(bpc::skel::read_bvh_motion(*control, model.skeleton()));
  } else {
    p.n_frames = frames.value_or(!timeline.empty() ? p.timeline.back().start_frame +
                                                                 static_cast<int>(std::lround(5 * model.fps()))
                                 : prefix ? static_cast<int>(p.prefix.rows()) + 120
                                          : 120);
    if (!edits.empty() && !kinematic) {
      // the unedited motion: its phase is what the edits change (with kinematics for the preview's ghost)
      if (preview)
        ghost = bpc::render::poses_of(ctx.generate(p).positions, model.fps());
      else
        ctx.generate_features(p);
      const bpc::phase::PhaseParams ph = ctx.extract_phase();
      p.control = model.apply_edits(ph, edits);
    }
  }
  const bpc::Motion* motion = &ctx.generate(p);
  if (kinematic && !edits.empty()) {
    if (preview && !control) ghost = bpc::render::poses_of(motion->positions, model.fps());
    std::vector<bpc::PartEditReport> report;
    motion = &ctx.edit_last(edits, &report);
    for (const auto& r : report) {
      const char kind = r.edit[r.edit.find('.') + 1];
      std::fprintf(stderr, "bpc: %s: %s %.3g; response of the part: %s %.2f (joint positions), %.2f (phase "
                   "extractor)\n", r.edit.c_str(), kind == 'A' ? "gain" : kind == 'F' ? "rate" : "frames", r.applied,
                   kind == 'S' ? "lag cycles" : "ratio", r.model_free, r.extractor);
    }
  }
  const bpc::Motion& m = *motion;
  std::optional<bpc::AtomicFile> preview_file;
  if (preview) {
    bpc::render::FilmstripOptions o;
    o.highlight = bpc::render::part_joints(model.skeleton(), edited_parts(edits));
    if (timeline.empty()) {
      o.title = "\"" + p.text + "\"";
    } else {
      for (const auto& e : timeline) o.title += (o.title.empty() ? "" : "; ") + e.text;
    }
    for (const auto& e : a.edits) o.title += "  " + e;
    preview_file.emplace(*preview, "preview image");
    preview_file->write(image_bytes(bpc::render::filmstrip(bpc::render::poses_of(m.positions, m.fps), model.skeleton(), o,
                                                           ghost ? &*ghost : nullptr),
                                    preview_format));
  }
  // Both outputs are complete temporary files before either replaces its target.
  std::optional<bpc::AtomicFile> out_file, json_file;
  if (out && format == OutFormat::Bvh) out_file.emplace(*out, "BVH output"), out_file->write(model.to_bvh(m, metres));
  if (out && format == OutFormat::Gltf)
    out_file.emplace(*out, "glTF output"),
        out_file->write(model.to_gltf(m, bpc::skel::gltf_file_kind(*out) == bpc::skel::GltfFile::Glb));
  if (json) json_file.emplace(*json, "JSON output"), json_file->write(model.to_json(m, 1));
  if (out_file) out_file->commit();
  if (json_file) json_file->commit();
  if (preview_file) preview_file->commit();
  std::string windows;
  if (!m.windows.empty()) {
    const auto& plan = m.windows;
    windows = ", " + std::to_string(plan.size()) + " window" + (plan.size() == 1 ? "" : "s");
    if (!m.seam_mismatch.empty()) {
      double mean = 0;
      for (double x : m.seam_mismatch) mean += x / static_cast<double>(m.seam_mismatch.size());
      char buf[64];
      std::snprintf(buf, sizeof buf, ", seam mismatch %.3f", mean);
      windows += buf;
    }
    if (!p.timeline.empty()) {  // as used: rounded to latent tokens; a segment's first window starts half a
      windows += ", segments at frames";  // transition (its overlap) before it
      for (size_t w = 0; w < plan.size(); ++w)
        if (w == 0 || plan[w].segment != plan[w - 1].segment)
          windows += " " + std::to_string(w == 0 ? 0 : plan[w].start + plan[w].overlap / 2);
    }
  }
  std::fprintf(stderr, "generated %d frames (%s, %d step%s, seed %llu%s%s)%s%s%s%s%s%s\n", m.n_frames(),
               bpc::sampler_kind_name(p.sampler), model.steps_for(p), model.steps_for(p) == 1 ? "" : "s",
               static_cast<unsigned long long>(p.seed), p.control.size() ? ", phase control" : "", windows.c_str(),
               out ? " -> " : "", out ? out->c_str() : "", json ? " -> " : "", json ? json->c_str() : "",
               preview ? " -> " : "", preview ? preview->c_str() : "");
  return 0;
}

// ---- phase ------------------------------------------------------------------------------------------------
int cmd_phase(const Args& a) {
  if (a.positional.size() != 1) usage_error("phase needs exactly one BVH file (bpc phase REF.bvh [--json])");
  const std::string path = a.positional[0];
  const auto plot_it = a.single.find("--plot"), cmp_it = a.single.find("--compare");
  const std::string* plot = plot_it == a.single.end() ? nullptr : &plot_it->second;
  const std::string* compare = cmp_it == a.single.end() ? nullptr : &cmp_it->second;
  if (compare && !plot) usage_error("--compare needs --plot OUT.png|OUT.svg");
  const ImageFormat plot_format = plot ? image_format("--plot", *plot) : ImageFormat::Png;
  require_file(path, "BVH file");
  if (compare) require_file(*compare, "comparison BVH");
  const std::string mdir = model_dir(a);
  if (plot) {
    std::vector<std::string> inputs = bpc_cli::model_files(mdir);
    inputs.push_back(path);
    if (compare) inputs.push_back(*compare);
    bpc_cli::check_output(*plot, inputs, "--plot");
  }
  const bpc::Model model = bpc::Model::load(mdir);
  bpc::Context ctx(model);
  const bpc::Mat f = model.load_bvh_features(path);
  const bpc::phase::PhaseParams p = ctx.extract_phase(model.normalise(f));
  const auto& parts = model.body_parts().parts();
  if (plot) {
    std::optional<bpc::phase::PhaseParams> p2;
    if (compare) p2 = ctx.extract_phase(model.normalise(model.load_bvh_features(*compare)));
    std::vector<bpc::render::PhaseSeries> series = {{fs::path(path).filename().string(), &p}};
    if (p2) series.push_back({fs::path(*compare).filename().string(), &*p2});
    bpc::render::PhasePlotOptions o;
    o.parts = parts;
    o.fps = model.fps();
    o.title = "phase parameters per body part (" + model.name() + ")";
    bpc::AtomicFile file(*plot, "plot output");
    file.write(image_bytes(bpc::render::phase_plot(series, o), plot_format));
    file.commit();
    std::fprintf(stderr, "plotted A, F, S of %d parts x %d channels -> %s\n", p.n_parts, p.n_channels, plot->c_str());
  }
  const int T = p.n_frames(), K = p.n_channels;
  const bpc::Mat* mats[4] = {&p.A, &p.F, &p.S, &p.B};
  const char* names[4] = {"A", "F", "S", "B"};
  if (a.json_flag) {
    nlohmann::json j;
    j["file"] = path;
    j["n_frames"] = T;
    j["fps"] = model.fps();
    j["channels"] = K;
    j["parts"] = parts;
    j["units"] = {{"A", "amplitude"}, {"F", "Hz"}, {"S", "cycles"}, {"B", "offset"}};
    nlohmann::json params = nlohmann::json::object();
    for (int q = 0; q < p.n_parts; ++q) {
      nlohmann::json pj = nlohmann::json::object();
      for (int k4 = 0; k4 < 4; ++k4) {
        nlohmann::json frames = nlohmann::json::array();
        for (int t = 0; t < T; ++t) {
          nlohmann::json row = nlohmann::json::array();
          for (int k = 0; k < K; ++k) row.push_back((*mats[k4])(t, p.col(q, k)));
          frames.push_back(row);
        }
        pj[names[k4]] = frames;
      }
      params[parts[q]] = pj;
    }
    j["parameters"] = params;
    std::cout << j.dump(1) << "\n";
    return 0;
  }
  std::printf("%s: %d frames at %g fps, %d body parts x %d phase channels (means over frames)\n", path.c_str(), T,
              model.fps(), p.n_parts, K);
  std::printf("%-10s %3s %10s %10s %10s %10s\n", "part", "ch", "A", "F (Hz)", "S (cyc)", "B");
  for (int q = 0; q < p.n_parts; ++q)
    for (int k = 0; k < K; ++k) {
      double v[4];
      for (int k4 = 0; k4 < 4; ++k4) v[k4] = mats[k4]->col(p.col(q, k)).cast<double>().mean();
      std::printf("%-10s %3d %10.4f %10.4f %10.4f %10.4f\n", parts[q].c_str(), k, v[0], v[1], v[2], v[3]);
    }
  return 0;
}

// ---- inspect ----------------------------------------------------------------------------------------------
nlohmann::json shorten(const nlohmann::json& j) {
  if (j.is_array() && j.size() > 8) return "[" + std::to_string(j.size()) + " values]";
  if (j.is_object()) {
    nlohmann::json o = nlohmann::json::object();
    for (auto it = j.begin(); it != j.end(); ++it) o[it.key()] = shorten(it.value());
    return o;
  }
  return j;
}

int cmd_inspect(const Args& a) {
  if (a.positional.size() > 1) usage_error("inspect takes one model directory");
  if (!a.positional.empty() && a.single.count("--model")) usage_error("give the model directory once (positional or --model)");
  const std::string dir = a.positional.empty() ? model_dir(a) : a.positional[0];
  const bpc::Model m = bpc::Model::load(dir);
  std::printf("model      %s (%s), format version %d\n", m.name().c_str(), m.dir().c_str(), m.format_version());
  std::printf("motion     %d features, %d joints, %g fps, 1 to %d frames\n", m.n_features(), m.n_joints(), m.fps(),
              m.max_frames());
  std::printf("text       %d-dim embedding, at most %d words\n", m.text_dim(), m.max_words());
  if (m.frames_per_token() > 0)
    std::printf("latent     [n, %d], n = ceil(frames / %d), at most %d\n", m.latent_dim(), m.frames_per_token(),
                m.n_latent());
  else
    std::printf("latent     [%d, %d]\n", m.n_latent(), m.latent_dim());
  std::string samplers;
  for (bpc::SamplerKind k : {bpc::SamplerKind::LCM, bpc::SamplerKind::DDIM, bpc::SamplerKind::Flow})
    if (m.has_sampler(k))
      samplers += std::string(samplers.empty() ? "" : ", ") + bpc::sampler_kind_name(k) +
                  (m.has_control(k) ? " (+ControlNet)" : "");
  std::printf("samplers   %s\n", samplers.c_str());
  if (m.phase_channels())
    std::printf("phase      %d parts x %d channels, manifold width %d%s%s\n", m.phase_parts(), m.phase_channels(),
                m.manifold_width(), m.phase_with_offset() ? " (with offsets B)" : "",
                m.has_phase_extractor() ? "" : " (no extractor)");
  const auto& d = m.defaults();
  std::printf("defaults   lcm %d steps w %g, ddim %d steps cfg %g, flow %d steps cfg %g, control strength %g\n",
              d.lcm_steps, d.lcm_guidance, d.ddim_steps, d.ddim_guidance, d.flow_steps, d.flow_guidance,
              d.control_strength);
  if (d.flow_late_t > 0)
    std::printf("           flow late guidance: cfg %g for flow times t <= %g\n", d.flow_late_guidance, d.flow_late_t);
  if (d.flow_inpaint_ramp > 0)
    std::printf("           flow inpaint ramp: %d latent tokens\n", d.flow_inpaint_ramp);
  if (d.flow_autoguidance > 0)
    std::printf("           flow autoguidance: w %g with denoiser_flow_guide (instead of CFG)\n", d.flow_autoguidance);
  std::printf("\n%-19s %-23s %10s %8s %12s\n", "component", "file", "bytes", "tensors", "parameters");
  std::int64_t bytes = 0, tensors = 0, params = 0;
  for (const auto& c : m.components()) {
    std::printf("%-19s %-23s %10lld %8lld %12lld%s\n", c.name.c_str(), c.file.c_str(), static_cast<long long>(c.bytes),
                static_cast<long long>(c.tensors), static_cast<long long>(c.parameters), c.used ? "" : "  (unknown, ignored)");
    bytes += c.bytes, tensors += c.tensors, params += c.parameters;
  }
  std::printf("%-19s %-23s %10lld %8lld %12lld\n\n", "total", "", static_cast<long long>(bytes),
              static_cast<long long>(tensors), static_cast<long long>(params));
  for (const auto& c : m.components())
    std::printf("%-19s %s\n", c.name.c_str(), shorten(nlohmann::json::parse(c.config_json)).dump().c_str());
  return 0;
}

// `bpc generate --help`: the usage, then the limits and defaults of the model that would be used (--model
// DIR or the default model) when it loads; without a model, a line saying so.
int print_generate_help(int argc, char** argv) {
  std::fputs(kGenerateUsage, stdout);
  std::string dir;
  for (int i = 2; i + 1 < argc; ++i)
    if (std::string(argv[i]) == "--model") dir = argv[i + 1];
  try {
    if (dir.empty()) dir = bpc::default_model_dir(BPC_DEFAULT_MODEL_DIR);
    const bpc::Model m = bpc::Model::load(dir);
    const auto& d = m.defaults();
    std::string lcm;
    for (int k : m.lcm_step_counts()) lcm += (lcm.empty() ? "" : ", ") + std::to_string(k);
    std::printf("\nmodel '%s' (%s): %g fps\n", m.name().c_str(), m.dir().c_str(), m.fps());
    if (m.frames_per_token() > 0)
      std::printf("  --frames     1 .. %d (one window up to %d, beyond that window by window)\n", bpc::kMaxLongFrames,
                  m.max_frames());
    else
      std::printf("  --frames     1 .. %d (no windowed generation: the latent is not time-invariant)\n", m.max_frames());
    std::printf("  --text       at most %d words; %zu vocabulary words, %d more through the word map\n", m.max_words(),
                m.vocabulary().size() - 2, m.word_map_size());
    std::printf("  samplers    ");
    for (bpc::SamplerKind k : {bpc::SamplerKind::LCM, bpc::SamplerKind::DDIM, bpc::SamplerKind::Flow})
      if (m.has_sampler(k)) std::printf(" %s%s", bpc::sampler_kind_name(k), m.has_control(k) ? " (+control)" : "");
    std::printf("\n");
    if (m.has_sampler(bpc::SamplerKind::LCM))
      std::printf("  lcm          steps %d (the model has %s), guidance w %g\n", d.lcm_steps, lcm.c_str(), d.lcm_guidance);
    if (m.has_sampler(bpc::SamplerKind::DDIM))
      std::printf("  ddim         steps %d (1 .. %d), CFG %g\n", d.ddim_steps, m.train_steps(), d.ddim_guidance);
    if (m.has_sampler(bpc::SamplerKind::Flow)) {
      std::printf("  flow         steps %d (1 .. %d), CFG %g\n", d.flow_steps, bpc::kMaxFlowSteps, d.flow_guidance);
      if (d.flow_late_t > 0)
        std::printf("  flow late    CFG %g for flow times t <= %g\n", d.flow_late_guidance, d.flow_late_t);
      if (d.flow_inpaint_ramp > 0) std::printf("  flow ramp    %d known latent tokens (--inpaint-ramp)\n", d.flow_inpaint_ramp);
      if (m.has_flow_guide())
        std::printf("  flow guide   --autoguidance %g (0 = CFG)\n", d.flow_autoguidance);
    }
    std::printf("  --strength   %g\n", d.control_strength);
  } catch (const bpc::Error& e) {
    std::printf("\n(no model loaded, so no model limits and defaults above: %s)\n", e.what());
  }
  return 0;
}

// Runs a subcommand and maps its errors to the exit status: usage errors (UsageError, or
// std::invalid_argument where `invalid_argument_is_usage`: `bpc batch`'s parser) -> 2 with a pointer to
// `help`, library errors -> 1, anything else -> 1 as an internal error.
template <class F>
int run_reporting_errors(const char* help, bool invalid_argument_is_usage, F&& f) {
  try {
    return f();
  } catch (const UsageError& e) {
    std::fprintf(stderr, "bpc: %s\n(run '%s' for usage)\n", e.msg.c_str(), help);
    return 2;
  } catch (const std::invalid_argument& e) {
    if (!invalid_argument_is_usage) {
      std::fprintf(stderr, "bpc: internal error: %s\n", e.what());
      return 1;
    }
    std::fprintf(stderr, "bpc: %s\n(run '%s' for usage)\n", e.what(), help);
    return 2;
  } catch (const bpc::Error& e) {
    std::fprintf(stderr, "bpc: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bpc: internal error: %s\n", e.what());
    return 1;
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc >= 2 && std::strcmp(argv[1], "batch") == 0) {
    for (int i = 2; i < argc; ++i)
      if (!std::strcmp(argv[i], "-h") || !std::strcmp(argv[i], "--help")) {
        std::fputs(bpc_cli::kBatchUsage, stdout);
        return 0;
      }
    return run_reporting_errors("bpc batch --help", true, [&] { return bpc_cli::cmd_batch(argc, argv, batch_model_dir); });
  }
  if (argc >= 2 && std::strcmp(argv[1], "response") == 0)  // tools/cli/response.cpp (prints its own --help)
    return run_reporting_errors("bpc response --help", false, [&] { return bpc_cli::cmd_response(argc, argv, batch_model_dir); });
  for (int i = 1; i < argc; ++i) {
    const std::string s = argv[i];
    if (s == "-h" || s == "--help" || (i == 1 && s == "help")) {
      const std::string cmd = i > 1 ? argv[1] : "";
      if (cmd == "generate") return print_generate_help(argc, argv);
      std::fputs(cmd == "phase"     ? kPhaseUsage
                 : cmd == "render"  ? kRenderUsage
                 : cmd == "inspect" ? kInspectUsage
                 : cmd == "version" ? kVersionUsage
                                    : kUsage,
                 stdout);
      return 0;
    }
    if (i == 1 && (s == "--version")) {
      std::printf("bpc %s\n", bpc::version());
      return 0;
    }
  }
  return run_reporting_errors("bpc --help", false, [&] {
    const Args a = parse_args(argc, argv);
    if (a.command == "generate") return cmd_generate(a);
    if (a.command == "phase") return cmd_phase(a);
    if (a.command == "inspect") return cmd_inspect(a);
    if (a.command == "render") return cmd_render(a);
    std::printf("bpc %s\n", bpc::version());
    return 0;
  });
}
