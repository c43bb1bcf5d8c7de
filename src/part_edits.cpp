// Kinematic phase edits of a generated motion (pipeline.hpp: edit_motion, Context::edit_last): an edit string
// resolved to joints, the part's frequency (for S in cycles and the periodic continuation) measured on its joint
// positions, skel::apply_part_edit doing the joint-space work, and the response of each edit measured for the
// report.
#include <cmath>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include "bpc/phase/response.hpp"
#include "bpc/pipeline.hpp"
#include "bpc/skeleton/part_edit.hpp"
#include "bpc/skeleton/skeleton.hpp"

namespace bpc {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kMinCycles = 2.0;  // cycles of a part in the motion for the periodic continuation
// The part's frequency and the report's model-free measures read at most this many frames (20 s at 20 fps)
// from the start of the edit's range: their spectrum grows with the square of the frames, and a long motion (up
// to kMaxLongFrames) would take minutes. From the start, because an F edit's clock starts there: the edited
// window then begins at the same frame of the motion as the unedited one (frequency_ratio matches their ends).
constexpr int kAnalysisFrames = 400;

// The skeleton motion of rows [start, start + n) of features f.
skel::Motion motion_of_rows(const Mat& f, const skel::Skeleton& s, int start, int n) {
  return skel::features_to_motion(f.middleRows(start, n), s);
}

// First row of the analysis window of an edit with frame weights w over T rows.
int analysis_start(const std::vector<double>& w, int T) {
  if (T <= kAnalysisFrames) return 0;
  int first = 0;
  while (first < T - 1 && w[static_cast<size_t>(first)] <= 0) ++first;
  return std::min(first, T - kAnalysisFrames);
}

// Mean over the named parts of a per-part measure, skipping undefined (NaN) values; NaN when all are.
template <class Fn>
double mean_over(const std::set<std::string>& parts, Fn fn) {
  double sum = 0;
  int n = 0;
  for (const auto& p : parts) {
    const double v = fn(p);
    if (std::isfinite(v)) sum += v, ++n;
  }
  return n ? sum / n : kNaN;
}

// Model-free response of an F edit of one part: the ratio of the part's dominant frequencies in two windows that
// hold the same stretch of the motion. The edited rows [a0, a0 + na) show the unedited rows [a0, a0 + nb) on the
// edit's clock (x0.5: 400 edited frames show 200 unedited ones), so the ratio reads the retime itself, not how
// the generated motion differs from one stretch to the next (the same-rows windows of a 2,000-frame walk read
// x0.5 as 1.0-1.1 for 3 of 5 seeds). `tau`: the edit's clock held at the clip's ends (source_clock). NaN when a
// window is too short for a spectrum (e.g. a frozen part, F x 0).
double frequency_ratio(const Mat& unedited, const Mat& edited, const skel::Skeleton& s, const std::vector<double>& tau,
                       int a0, int an, const std::string& part) {
  const int last = a0 + an - 1;
  int na = 0;
  while (na < an && tau[static_cast<size_t>(a0 + na)] <= last) ++na;
  if (na < phase::kResponseMinFrames) return kNaN;
  const int nb = std::min(an, static_cast<int>(std::ceil(tau[static_cast<size_t>(a0 + na - 1)])) - a0 + 1);
  if (nb < phase::kResponseMinFrames) return kNaN;
  // the edited spectrum's band is the unedited one's on the edit's clock (a slow part slowed stays in band)
  const double rate = (tau[static_cast<size_t>(a0 + na - 1)] - a0) / (na - 1);
  return phase::response_detail::ratio(
      phase::dominant_frequency(motion_of_rows(edited, s, a0, na), s, part, phase::kResponseMinHz * rate),
      phase::dominant_frequency(motion_of_rows(unedited, s, a0, nb), s, part));
}

// The source time of an F / S edit's clock per output frame, not continued periodically past the clip's end.
std::vector<double> source_clock(skel::PartEdit pe, int T) {
  pe.period = 0;
  return skel::detail::edit_clock(pe, T);
}

void check_kinematic_edit(const phase::PhaseEdit& e) {
  const std::string what = "edit '" + e.to_string() + "'";
  BPC_CHECK(!e.channel, what, ": a kinematic edit moves a whole body part; phase-channel edits need the control "
            "edit mode (the Phase ControlNet: --edit-mode control)");
  BPC_CHECK(e.kind == 'A' || e.kind == 'F' || e.kind == 'S', what, ": ", e.kind,
            " edits need the control edit mode (kinematic edits are A, F and S)");
  BPC_CHECK(std::isfinite(e.value), what, ": the value is not finite");
  if (e.kind != 'S')
    BPC_CHECK(e.value >= 0 && e.value <= phase::kMaxEditScale, what, ": the scale must be in [0, ",
              phase::kMaxEditScale, "]");
  else
    BPC_CHECK(std::abs(e.value) <= phase::kMaxEditShift, what, ": the shift must be within +-", phase::kMaxEditShift,
              " cycles");
}

}  // namespace

Motion edit_motion(Context& ctx, const Motion& motion, const std::vector<phase::PhaseEdit>& edits,
                   std::vector<PartEditReport>* report) {
  const Model& model = ctx.model();
  const skel::Skeleton& s = model.skeleton();
  const phase::BodyParts& bp = model.body_parts();
  BPC_CHECK(motion.features.cols() == model.n_features(), "kinematic edits: the motion has ", motion.features.cols(),
            " feature columns, the model ", model.n_features());
  const int T = static_cast<int>(motion.features.rows());
  BPC_CHECK(T >= 2, "kinematic edits: the motion has ", T, " frame(s), an edit needs at least 2");
  BPC_CHECK(motion.features.allFinite(), "kinematic edits: the motion's features contain NaN or infinity");
  // Every edit is checked (and its range and parts resolved) before any is applied.
  std::vector<std::vector<double>> weights;
  std::vector<std::set<std::string>> parts;
  for (const auto& e : edits) {
    check_kinematic_edit(e);
    try {
      weights.push_back(phase::edit_weights(T, e.start, e.end, e.blend));
      std::set<std::string> names;
      for (int q : bp.resolve(e.part)) names.insert(bp.parts()[static_cast<size_t>(q)]);
      parts.push_back(names);
    } catch (const Error& err) {
      fail("edit '", e.to_string(), "': ", err.what());
    }
  }
  const bool extractor = model.has_phase_extractor();
  const double fps = model.fps();
  Mat f = motion.features;
  std::vector<PartEditReport> rep;
  for (size_t i = 0; i < edits.size(); ++i) {
    const phase::PhaseEdit& e = edits[i];
    const std::set<std::string>& names = parts[i];
    skel::PartEdit pe;
    std::set<int> joints;
    for (const auto& n : names) {
      const auto it = s.part_joints.find(n);
      BPC_CHECK(it != s.part_joints.end(), "edit '", e.to_string(), "': the skeleton has no joints for part '", n, "'");
      joints.insert(it->second.begin(), it->second.end());
    }
    pe.joints.assign(joints.begin(), joints.end());
    pe.kind = e.kind;
    pe.weight = weights[i];
    pe.root_follows = names.count("left_low") && names.count("right_low");
    const int a0 = analysis_start(pe.weight, T), an = std::min(T, kAnalysisFrames);
    const skel::Motion before = motion_of_rows(f, s, a0, an);
    PartEditReport r;
    r.edit = e.to_string();
    const double hz = an >= phase::kResponseMinFrames
                          ? mean_over(names, [&](const std::string& p) { return phase::dominant_frequency(before, s, p); })
                          : kNaN;
    r.part_hz = std::isfinite(hz) ? hz : 0.0;
    // The clock continues periodically beyond the clip only for a part that repeats: at least kMinCycles
    // cycles in the motion. A one-off gesture (raise a hand) retimed faster ends early and holds its last pose
    // instead of starting over.
    pe.period = r.part_hz * T / fps >= kMinCycles ? fps / r.part_hz : 0.0;
    if (e.kind == 'S') {
      BPC_CHECK(r.part_hz * T / fps >= 0.5, "edit '", e.to_string(), "': '", e.part, "' does not oscillate in this ",
                "motion (dominant frequency ", r.part_hz, " Hz over ", T, " frames), so a shift in cycles is undefined");
      pe.value = e.value * fps / r.part_hz;  // the part shows at frame t what it did at t + k
    } else {
      pe.value = e.value;
    }
    Mat edited = skel::apply_part_edit(f, s, pe);
    r.applied = pe.value;
    // the response, for the report
    const skel::Motion after = motion_of_rows(edited, s, a0, an);
    const std::vector<double> tau = e.kind == 'F' ? source_clock(pe, T) : std::vector<double>();
    r.model_free = mean_over(names, [&](const std::string& p) {
      if (e.kind == 'A') return phase::response_detail::ratio(phase::part_amplitude(after, s, p), phase::part_amplitude(before, s, p));
      if (an < phase::kResponseMinFrames) return kNaN;
      if (e.kind == 'F') return frequency_ratio(f, edited, s, tau, a0, an, p);
      return phase::response_lag(after, before, s, p);
    });
    r.extractor = kNaN;
    if (extractor) {
      const phase::PhaseParams pb = ctx.extract_phase(model.normalise(f)), pa = ctx.extract_phase(model.normalise(edited));
      r.extractor = mean_over(names, [&](const std::string& p) {
        const int q = bp.resolve(p)[0];
        if (e.kind == 'A') return phase::response_detail::ratio(phase::mean_amplitude(pa, q), phase::mean_amplitude(pb, q));
        if (e.kind == 'S') return phase::mean_shift(pa, pb, q);
        const int k = phase::strongest_channel(pb, q);  // advance rates as speeds (the sign is the direction)
        return phase::response_detail::ratio(std::abs(phase::phase_advance_rate(pa, q, k, fps)),
                                             std::abs(phase::phase_advance_rate(pb, q, k, fps)));
      });
    }
    rep.push_back(r);
    f = std::move(edited);
  }
  Motion out;
  out.features = f;
  out.features_norm = model.normalise(f);
  out.fps = motion.fps;
  out.foot_lock = motion.foot_lock;
  out.windows = motion.windows;
  out.seam_mismatch = motion.seam_mismatch;
  model.kinematics(out);
  if (report) *report = std::move(rep);
  return out;
}

}  // namespace bpc
