// bpc/pipeline.hpp - the generation pipeline of bpc as a C++ API (docs/api.md): load an exported model
// directory, generate motion from text with LCM / DDIM / rectified flow, extract body-part phase, edit it and
// generate again under Phase ControlNet control. The numerical twin of tools/bpc_ref/pipeline.py.
//
//   bpc::Model model = bpc::Model::load("data/model");        // immutable, share between threads
//   bpc::Context ctx(model);                                    // one per thread (scratch buffers)
//   bpc::GenerateParams p;
//   p.text = "a person waves with the right hand"; p.n_frames = 120; p.seed = 7;
//   const bpc::Motion& m = ctx.generate(p);                     // features, joints, rotations
//   bpc::phase::PhaseParams ph = ctx.extract_phase(m.features_norm);
//   p.control = model.apply_edits(ph, {"right_arm.A*=1.5", "legs.F*=0.5"});   // the edited manifold
//   ctx.generate(p);                                            // the edited motion
//   model.write_bvh("edited.bvh", ctx.last());
//
// Errors are bpc::Error with a message naming what is wrong (file, component, parameter, body part, ...).
//
// Threading: a Model is immutable after load() (copies share the same components); any number of Contexts
// on any number of threads may use one Model at the same time. A Context is used by one thread at a time.
// Allocation: Context::generate_features() allocates nothing after the first call with the same sizes
// (sampler, steps, frames, control or not), apart from what Eigen's multi-threaded GEMM does when OpenMP runs
// it on several threads; generate() adds the kinematics (joint positions, rotations), which allocate.
//
// The implementation is compiled once, in src/pipeline.cpp (this header is light: no kernel code).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "bpc/core/error.hpp"
#include "bpc/core/tensor.hpp"
#include "bpc/phase/edits.hpp"
#include "bpc/phase/params.hpp"
#include "bpc/phase/parts.hpp"
#include "bpc/sampler/samplers.hpp"

namespace bpc {

namespace skel {
class Skeleton;
}

/// Thrown by Context::generate / generate_features when the progress callback asked to stop.
class Cancelled : public Error {
 public:
  explicit Cancelled(const std::string& message) : Error(message) {}
};

/// Progress of a generation: called before each sampler step with (step, total) = (0, steps) ...
/// (steps - 1, steps), then once with (steps, steps) when the motion is decoded. Return false to stop:
/// the generation throws bpc::Cancelled and the context keeps its previous motion.
using ProgressFn = std::function<bool(int step, int total)>;

/// The most rectified-flow steps a generation may take.
constexpr int kMaxFlowSteps = 10000;

/// The model directory's format version this library reads (model.json "format_version").
constexpr int kModelFormatVersion = 2;
/// The oldest model.json "format_version" this library still reads (1: no frames_per_token / PAE norm keys).
constexpr int kMinModelFormatVersion = 1;

/// One component of a model directory (model.json "components" entry + what the loader found).
struct ComponentInfo {
  std::string name;             ///< e.g. "vae", "denoiser_lcm", "controlnet_flow"
  std::string file;             ///< file name inside the model directory
  std::string sha256;           ///< checksum (verified at load)
  std::string config_json;      ///< the component's config, JSON text
  std::int64_t bytes = 0;       ///< file size
  std::int64_t tensors = 0;     ///< number of arrays in the .npz
  std::int64_t parameters = 0;  ///< total number of values in the .npz
  bool used = false;            ///< false for a component this library does not know (ignored)
};

/// The most frames one generation may have (windowed beyond the model's max_frames: GenerateParams).
constexpr int kMaxLongFrames = 20000;
/// The largest GenerateParams::inpaint_ramp (latent tokens; beyond a window's known tokens it only lowers every
/// known token's weight further).
constexpr int kMaxInpaintRamp = 1000;
/// Default overlap of consecutive windows of a long motion, and default length of a timeline's transitions:
/// 32 frames (1.6 s at 20 fps) as whole latent tokens, kDefaultOverlapFrames / frames_per_token of them (4
/// tokens of 8 frames, 8 of 4); at most half a window; a transition: an even number, at least 2 tokens.
constexpr int kDefaultOverlapFrames = 32;

/// One entry of a text timeline: from start_frame on (until the next entry's start), the motion follows `text`
/// (or `embedding` [1, text_dim] when not empty).
struct TimelineSegment {
  int start_frame = 0;
  std::string text;
  Mat embedding;
};

/// One window of a windowed generation (Model::plan_windows): frames [start, start + frames), following
/// timeline segment `segment`; its first `overlap` frames overlap what the windows before it made (the features
/// are cross-faded there) and its first `inpainted` frames (a whole number of latent tokens) are conditioned on
/// their latent (latent inpainting during sampling).
struct WindowPlan {
  int start = 0, frames = 0, overlap = 0, inpainted = 0, segment = 0;
};

/// model.json "sampling": the defaults a GenerateParams field left empty takes.
struct SamplingDefaults {
  int lcm_steps = 1, ddim_steps = 50, flow_steps = 20;
  double lcm_guidance = 7.5, ddim_guidance = 7.5, flow_guidance = 5.0, control_strength = 1.0;
  /// flow: "flow_late_guidance" / "flow_late_t", the CFG scale of the steps at flow time t <= flow_late_t
  /// (LateGuidance; flow_late_t 0 = off, the default)
  double flow_late_guidance = 1.0, flow_late_t = 0.0;
  /// flow: "flow_inpaint_ramp", GenerateParams::inpaint_ramp's default for the flow sampler (LCM / DDIM: 0)
  int flow_inpaint_ramp = 0;
  /// flow: "flow_autoguidance", GenerateParams::autoguidance's default (0 = off: classifier-free guidance);
  /// > 0 needs the component denoiser_flow_guide
  double flow_autoguidance = 0.0;
};

/// What to generate. Text or embedding; everything left empty takes the model's default.
struct GenerateParams {
  std::string text;              ///< UTF-8 prompt (used when `embedding` is empty)
  Mat embedding;                 ///< [1, text_dim] text embedding; empty = embed `text`
  /// 1 .. kMaxLongFrames frames at the model's fps. Beyond max_frames the motion is generated window by
  /// window (needs a time-invariant latent: frames_per_token > 0); see `overlap_frames`.
  int n_frames = 120;
  std::uint64_t seed = 0;        ///< noise seed (bpc::Rng, the same stream as tools/bpc_ref/rng.py)
  SamplerKind sampler = SamplerKind::LCM;
  int steps = 0;                 ///< 0 = model default; LCM: a key of model.json schedule.lcm_timesteps
  std::optional<double> guidance;  ///< LCM: the embedded w; DDIM / flow: the CFG scale (1 = no uncond. call)
  Mat control;                   ///< phase manifold [n_frames, manifold_width]; empty = no control
  std::optional<double> strength;  ///< ControlNet residual scale (default: model.json control_strength)
  /// flow only: the CFG scale of the low-noise steps, t <= late_guidance_t (default: model.json flow_late_guidance
  /// / flow_late_t; late_guidance_t 0 turns it off). docs/pipeline.md "Late guidance".
  std::optional<double> late_guidance, late_guidance_t;
  /// Windowed generation: after sampling, the last `inpaint_ramp` known (inpainted) latent tokens of a window
  /// blend from the known latent into the sampler's own (token i of n known keeps min(1, (n - i) / (ramp + 1)) of
  /// the known one), so the window's latent has no step where the known tokens end; 0 = every known token set
  /// to the known latent. 0 .. kMaxInpaintRamp; default: model.json flow_inpaint_ramp for flow, 0 for LCM / DDIM.
  /// docs/long_motion.md "The seam".
  std::optional<int> inpaint_ramp;
  /// flow only: autoguidance weight w (Karras et al. 2024, "Guiding a diffusion model with a bad version of
  /// itself"): every step uses v = g + w (v_c - g), v_c the flow backbone's conditional velocity (with the
  /// ControlNet when controlled) and g that of the model's weaker guide backbone (component denoiser_flow_guide)
  /// on the same text, instead of classifier-free guidance; 0 = off (CFG with `guidance`). >= 0; default:
  /// model.json flow_autoguidance. Exclusive with an explicit `guidance` / `late_guidance` while it is on.
  /// docs/pipeline.md "Autoguidance".
  std::optional<double> autoguidance;
  /// z_T [n, latent_dim] with n = Model::latent_tokens(n_frames); empty = drawn from `seed`. The Rng still draws (and discards) z_T first,
  /// so LCM's re-noising tensors are those of `seed` either way.
  Mat initial_noise;
  /// A text timeline (empty = `text` / `embedding` for the whole motion; then those must be empty): segment i
  /// from timeline[i].start_frame to the next one's start. The first starts at frame 0, starts increase, each
  /// segment is at least one transition long; starts are rounded to the nearest latent token
  /// (frames_per_token frames). Generated window by window (as a long motion), the text switched per window.
  std::vector<TimelineSegment> timeline;
  /// Windowed generation (n_frames > max_frames, or a timeline): frames shared by consecutive windows of one
  /// text (0 = kDefaultOverlapFrames; rounded to whole tokens, 1 token .. half a window). The shared
  /// tokens of each window are inpainted with the previous window's latent (noised to each step's level) and
  /// the decoded features cross-faded over them.
  int overlap_frames = 0;
  /// Length of a timeline's transitions (0 = kDefaultOverlapFrames; rounded to an even number of
  /// tokens, at least 2): centred on each segment start; its first half is inpainted from the previous text's
  /// latent, over all of it the features fade from the previous text's motion to the next one's.
  int transition_frames = 0;
  /// A motion to continue: unnormalised features [P, D] (e.g. Model::load_bvh_features), at least one latent
  /// token (frames_per_token frames) and fewer than n_frames, which counts them: the result's first P frames
  /// are this motion (its last overlap frames cross-faded into the continuation), then `text` goes on. Its
  /// last whole tokens are encoded with the VAE and inpainted into the first generated window. Windowed
  /// (needs a time-invariant latent). With a timeline, segment 0 continues the prefix and the timeline's frames
  /// count the prefix (frame 0 = its first frame): segment 1's transition must begin after the prefix. Empty = none.
  Mat prefix;
  /// Windowed generation: condition each window on the previous one's latent (true), or generate the windows
  /// independently and only cross-fade them (false: the baseline of docs/long_motion.md).
  bool inpaint = true;
  /// Foot-skating clean-up (skel::foot_lock, include/bpc/skeleton/foot_lock.hpp) in the positions, BVH and JSON
  /// made from the motion: contact feet are pinned, the root re-solved on the ground plane and the legs' hip,
  /// knee and ankle rotations by two-bone IK, feet kept above the floor. The features and every other joint
  /// rotation are never changed. false = the motion exactly as decoded.
  bool foot_lock = true;
};

/// A generated motion. Features are at the model's fps, one row per frame.
struct Motion {
  Mat features_norm;  ///< [T, D] normalised features (the VAE decoder's output)
  Mat features;       ///< [T, D] features_norm * std + mean
  Mat positions;      ///< [T, J * 3] global joint positions, metres (recover_from_ric); empty from generate_features
  Mat rotations;      ///< [T, J * 4] local joint rotations, unit quaternions w x y z (joint 0 global)
  double fps = 20;
  bool foot_lock = true;  ///< GenerateParams::foot_lock of the generation: applied to positions, BVH, JSON
  /// A windowed generation's windows (Model::plan_windows; empty for one window) and, per window after the
  /// first, how much it disagreed with the motion before it over their overlap, before the cross-fade: the RMS
  /// of the difference of the normalised features (0 = identical; for the shipped model ~0.35 with inpainting,
  /// ~1.0 for windows generated independently: docs/long_motion.md).
  std::vector<WindowPlan> windows;
  std::vector<double> seam_mismatch;
  int n_frames() const { return static_cast<int>(features.rows()); }
};

/// What one kinematic edit did (edit_motion's report), in edit order. Measured on the motion before and after
/// that edit (phase/response.hpp).
struct PartEditReport {
  std::string edit;       ///< the edit (phase::PhaseEdit::to_string)
  double applied = 1;     ///< A: the gain on the rotations' deviation; F: the clock rate; S: the shift in frames
  double part_hz = 0;     ///< the edited parts' model-free dominant frequency before the edit (Hz; 0 = none)
  /// Model-free response of the edited parts (joint positions): A: part_amplitude ratio; F: dominant-frequency
  /// ratio of two windows holding the same stretch of the motion (the edited one on the edit's clock); S:
  /// response_lag in cycles. NaN where undefined (a motionless part).
  double model_free = 0;
  /// The phase extractor's response of the edited parts (re-extracted): A: mean-A ratio; F: phase advance-rate
  /// ratio; S: mean phase shift in cycles. NaN without a phase extractor.
  double extractor = 0;
};

/// How a model reads a text (Model::read_text): the words as the text encoder sees them, the words it mapped
/// through the model's word map (word_map.json: WordNet synonyms, hypernyms and inflections of vocabulary
/// words, tools/bpc_ref/wordmap.py) and the words that stay unknown (encoded as <unk>).
struct TextReading {
  std::vector<std::string> words;                           ///< one per word of the text: vocabulary words, "<unk>"
  std::vector<std::pair<std::string, std::string>> mapped;  ///< {written, read} per mapped word, in text order
  std::vector<std::string> unknown;                         ///< words neither known nor mapped, in text order
  int known = 0;  ///< words in the vocabulary or mapped into it; 0 = generation refuses the text
  /// `words` joined with single spaces ("a person jogs <unk>").
  std::string text() const;
};

namespace detail {
struct ModelImpl;
struct ContextImpl;
}  // namespace detail

/// A loaded model directory: every component present, motion statistics, skeleton, vocabulary, schedule.
/// Immutable; copies share the components (cheap to copy, safe to share between threads).
class Model {
 public:
  /// Reads dir/model.json, checks the format version and the SHA-256 of every file (an error names the file),
  /// builds every known component present, loads motion_stats.npz and the skeleton.
  /// Requires vae, text_encoder and at least one denoiser.
  static Model load(const std::string& dir);

  const std::string& dir() const;
  const std::string& name() const;
  int format_version() const;
  const std::vector<ComponentInfo>& components() const;
  const SamplingDefaults& defaults() const;

  int max_frames() const;     ///< VAE max_frames
  int n_features() const;     ///< D (VAE nfeats = skeleton feature_dim)
  int n_joints() const;       ///< J (skeleton)
  int text_dim() const;
  int max_words() const;
  int n_latent() const;         ///< the VAE's latent tokens at max_frames (the most a clip has)
  int latent_dim() const;
  int frames_per_token() const;  ///< VAE frames_per_token: > 0 = time-invariant layout, 0 = n_latent always
  /// Latent tokens of a clip of n_frames (1 .. max_frames): n_latent, or ceil(n_frames / frames_per_token)
  /// with the time-invariant layout. z_T and every LCM re-noising are [latent_tokens(n_frames), latent_dim].
  int latent_tokens(int n_frames) const;
  double fps() const;
  bool has_sampler(SamplerKind k) const;   ///< the denoiser of that sampler is present (ddim = denoiser_ddpm)
  bool has_control(SamplerKind k) const;   ///< a Phase ControlNet for that sampler is present
  bool has_phase_extractor() const;
  int phase_parts() const;       ///< body parts of the phase model (5)
  int phase_channels() const;    ///< K per part (0 without an extractor and a ControlNet)
  bool phase_with_offset() const;  ///< the manifold carries B
  int manifold_width() const;    ///< 2 P K (+ P K with offsets)
  /// The LCM step counts the model has timestep tables for (ascending), and the DDPM training steps (the
  /// DDIM step limit).
  std::vector<int> lcm_step_counts() const;
  int train_steps() const;
  /// Steps a generation with `p` would use (p.steps or the default), and its guidance.
  int steps_for(const GenerateParams& p) const;
  double guidance_for(const GenerateParams& p) const;
  /// The flow sampler's late guidance for `p` (p's fields, else the model's defaults; off for LCM and DDIM).
  LateGuidance late_guidance_for(const GenerateParams& p) const;
  /// The inpaint ramp (tokens) a generation with `p` uses (GenerateParams::inpaint_ramp, else the model's
  /// default for p.sampler).
  int inpaint_ramp_for(const GenerateParams& p) const;
  /// The autoguidance weight a generation with `p` uses (GenerateParams::autoguidance, else the model's
  /// flow_autoguidance for flow; 0 = classifier-free guidance, always 0 for LCM / DDIM).
  double autoguidance_for(const GenerateParams& p) const;
  /// Whether the model has the guide backbone autoguidance needs (component denoiser_flow_guide).
  bool has_flow_guide() const;

  const skel::Skeleton& skeleton() const;
  const phase::BodyParts& body_parts() const;
  const RowVec& feature_mean() const;  ///< [1, D] (motion_stats.npz mean)
  const RowVec& feature_std() const;   ///< [1, D] (motion_stats.npz std)
  Mat normalise(const MatRef& features) const;
  Mat denormalise(const MatRef& features_norm) const;

  /// A user's reference motion: BVH file of T frames (at the model's fps after resampling) -> unnormalised
  /// features [T, D] (skel::bvh_to_control_features: the last row's velocities extrapolated), so that a motion
  /// generated at T frames and read back as control is T frames again. Normalise before extract_phase.
  Mat load_bvh_features(const std::string& path) const;
  /// Edits (strings, phase::parse_edit grammar, or structs) applied in order; returns the edited parameters.
  phase::PhaseParams edit_params(const phase::PhaseParams& params, const std::vector<phase::PhaseEdit>& edits) const;
  phase::PhaseParams edit_params(const phase::PhaseParams& params, const std::vector<std::string>& edits) const;
  /// The phase manifold [T, manifold_width] of `params` (with the model's offset setting).
  Mat manifold(const phase::PhaseParams& params) const;
  /// edit_params + manifold: what GenerateParams::control takes.
  Mat apply_edits(const phase::PhaseParams& params, const std::vector<std::string>& edits) const;
  Mat apply_edits(const phase::PhaseParams& params, const std::vector<phase::PhaseEdit>& edits) const;

  /// The words of `text` that are neither in the vocabulary nor in the word map (generated as <unk>), in
  /// text order. Throws bpc::Error for a text without words or with more than max_words words (as embedding
  /// does).
  std::vector<std::string> unknown_words(const std::string& text) const;
  /// How the model reads `text`: the word map applied, mapped and unknown words (TextReading). Throws
  /// bpc::Error for a text without words or with more than max_words words; a text in which no word is known
  /// (known == 0) is returned as such here, and refused by embedding and generation.
  TextReading read_text(const std::string& text) const;
  /// The vocabulary (model.json "vocabulary": "<pad>", "<unk>", then the words).
  const std::vector<std::string>& vocabulary() const;
  /// Entries of the model directory's word map (word_map.json; 0 when the directory has none).
  int word_map_size() const;

  /// Kinematics of features [T, D] (unnormalised): fills m.positions and m.rotations.
  void kinematics(Motion& m) const;
  /// BVH / JSON of a motion (its unnormalised features), via the skeleton module.
  std::string to_bvh(const Motion& m) const;
  std::string to_json(const Motion& m, int indent = -1) const;
  /// BVH with the skeleton in metres instead of the default centimetres (BvhWriteOptions::metres).
  std::string to_bvh(const Motion& m, bool metres) const;
  /// glTF 2.0 (skel::motion_to_gltf): a skinned skeleton with one animation; binary .glb when `binary`.
  std::string to_gltf(const Motion& m, bool binary) const;
  void write_bvh(const std::string& path, const Motion& m) const;
  void write_bvh(const std::string& path, const Motion& m, bool metres) const;
  /// Writes glTF (.gltf, JSON with the buffer embedded as a data: URI) or GLB (.glb): chosen by `path`'s
  /// extension; any other extension is a bpc::Error.
  void write_gltf(const std::string& path, const Motion& m) const;
  void write_json(const std::string& path, const Motion& m, int indent = -1) const;

  /// True when `p` is generated window by window: n_frames > max_frames, a timeline or a prefix.
  bool windowed(const GenerateParams& p) const;
  /// The windows a windowed generation of `p` makes, in order (validate(p) first; throws as it does).
  std::vector<WindowPlan> plan_windows(const GenerateParams& p) const;

  /// Throws bpc::Error when `p` cannot be generated by this model (frames, sampler, steps, guidance,
  /// strength, NaN / shape of embedding, control and noise). generate() calls it first.
  void validate(const GenerateParams& p) const;

  const detail::ModelImpl& impl() const { return *impl_; }

 private:
  std::shared_ptr<const detail::ModelImpl> impl_;
  friend class Context;
};

/// Per-thread state: scratch buffers of every component and the last generated motion.
class Context {
 public:
  explicit Context(const Model& model);
  ~Context();
  Context(Context&&) noexcept;
  Context& operator=(Context&&) noexcept;
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  const Model& model() const;

  /// OpenMP threads this context's calls use (0 = the OpenMP default: $OMP_NUM_THREADS or every core). Set
  /// for the calling thread during each call and restored afterwards. Throws bpc::Error for n < 0.
  void set_threads(int n);
  int threads() const;
  /// The progress / cancel callback of generate() and generate_features() (empty = none).
  void set_progress(ProgressFn fn);

  /// Text embedding [1, text_dim] of `text` (the word map applied); `unknown` (nullable) receives the words
  /// neither in the vocabulary nor mapped. Throws bpc::Error when no word of the text is known.
  Mat embed(const std::string& text, std::vector<std::string>* unknown = nullptr);
  /// The same, with how the text was read (mapped and unknown words) into `reading` (nullable).
  Mat embed(const std::string& text, TextReading* reading);
  /// Generates into last(): features_norm and features only (no allocation after the first call with the
  /// same sizes when `p.embedding` is given).
  const Motion& generate_features(const GenerateParams& p);
  /// generate_features + kinematics (positions, rotations).
  const Motion& generate(const GenerateParams& p);
  /// The last generated motion (empty before the first generate).
  const Motion& last() const;
  bool has_last() const;

  /// edit_motion on the last generated motion, which it replaces (with its kinematics) when every edit
  /// succeeded; on an error the last motion stays as it was.
  const Motion& edit_last(const std::vector<phase::PhaseEdit>& edits, std::vector<PartEditReport>* report = nullptr);

  /// Phase parameters of normalised features [T, D] (T >= 1). Throws without a phase extractor or for
  /// non-finite features.
  phase::PhaseParams extract_phase(const MatRef& features_norm);
  void extract_phase(const MatRef& features_norm, phase::PhaseParams& out);
  /// Of the last generated motion.
  phase::PhaseParams extract_phase();

 private:
  std::unique_ptr<detail::ContextImpl> impl_;
};

/// Kinematic phase edits (include/bpc/skeleton/part_edit.hpp): each edit of `edits`, in order, changes the
/// named parts' joint rotations in `motion` itself (A x s: their deviation from the mean rotation scaled by s;
/// F x f: retimed by f; S + d: shifted by d cycles of the part's model-free dominant frequency, measured on at
/// most 400 frames from the start of the edit's range, as the report's responses) and leaves every
/// other joint's rotation exactly as it was; the result has the same frames. Both legs edited: the root's
/// travel follows them. The paper's alternative, regenerating under the edited phase with the Phase ControlNet
/// (GenerateParams::control), re-synthesises the whole body but follows edits weakly with the shipped model
/// (docs/pipeline.md, "Edit modes"). Throws bpc::Error naming the edit for a channel edit ('right_arm.A.0*=2': kinematic
/// edits move whole parts), a B edit, a frame range outside the motion, an unknown part, a scale outside
/// [0, kMaxEditScale], an S edit of a part that does not oscillate, and for a motion with fewer than 2 frames or
/// non-finite features.
Motion edit_motion(Context& ctx, const Motion& motion, const std::vector<phase::PhaseEdit>& edits,
                   std::vector<PartEditReport>* report = nullptr);

/// The parts of a text joined by the word "then", as a text timeline's texts: "a person walks forward and then
/// waves" -> {"a person walks forward", "waves"}. Each part is its words (tokenize: lower-case a-z) joined by
/// single spaces; an "and" right before "then" is dropped, and so are empty parts. A text without "then" is
/// one part (its words); a text without words gives none.
std::vector<std::string> split_then(const std::string& text);

/// The library version ("0.1.0").
const char* version();

/// The directories, in order, where a default model is looked for: $BPC_MODEL_DIR (else $BPC_MODEL) when
/// set; the installed layout next to the binary that contains bpc (LIBDIR/../share/bpc/model for libbpc.so,
/// BINDIR/../share/bpc/model for a program linking libbpc.a, as installed by cmake --install); then
/// `fallback` when not empty (the bpc CLI passes the source tree's data/model: the build tree).
std::vector<std::string> default_model_dirs(const std::string& fallback = "");
/// The environment's choice when set (not checked), else the first of default_model_dirs(fallback) that
/// holds a model.json. Throws bpc::Error listing every directory tried when there is none.
std::string default_model_dir(const std::string& fallback = "");

}  // namespace bpc
