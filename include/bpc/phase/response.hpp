// bpc/phase/response.hpp - how well a phase edit was followed: the response of a generated motion to an
// edit of its phase, measured on the motion itself (model-free) and through the phase extractor (closed
// loop), per body part (issue #10; docs/pipeline.md "Response of an edit"; the CLI: `bpc response`).
//
// Inputs: the unedited motion and the edited motion (global joint positions, skel::Motion; a bpc::Motion's
// positions convert with positions_motion), and for the closed loop their extracted PhaseParams plus the
// commanded parameters (the unedited ones with the edits applied, Model::edit_params).
//
// Model-free measures work on root-relative, heading-frame trajectories: r_j[t] = Ry(psi[t])^T (p_j[t] -
// p_Hips[t]), psi = skel::heading (facing from hips + shoulders). They are blind to where the character
// walks or turns, so an arm edit is judged by the arm's motion relative to the body only.
//   part_amplitude      sum over the part's joints of the std of r_j (metres)
//   dominant_frequency  peak of the zero-padded Hann spectrum (>= 0.2 Hz) of the end effector's (Hand, Foot,
//                       Head) largest-variance axis of r (Hz)
//   response_lag        shift of the edited end effector's trajectory against the unedited one that maximises
//                       their cross-correlation, in cycles of the unedited dominant frequency (positive = the
//                       edited motion runs ahead)
//   part_changes        RMS over frames and the part's joints of |r_edited - r_unedited| (metres)
// Closed-loop measures read the extractor's parameters of one part:
//   mean_amplitude      mean A over frames and channels
//   phase_advance_rate  angle of sum_t z[t+1] conj z[t], z = A exp(2 pi i S), of one channel, in Hz
//   mean_shift          circular mean over frames and channels of wrap(S_edited - S_unedited) (cycles)
// measure_response combines them into one PartResponse per body part, with locality = a non-edited part's
// change / the edited parts' change.
//
// Every function is pure (no state; it allocates its scratch vectors, nothing is meant for a real-time loop).
// Errors are bpc::Error: motions of different frame or joint counts or frame rates, fewer than
// kResponseMinFrames frames, a motion that does not fit the skeleton, unknown body parts, parameters of
// different shapes. A measure that is undefined for the data (a motionless part, a zero denominator) is NaN.
#pragma once

#include <glm/glm.hpp>

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <string>
#include <vector>

#include "bpc/core/error.hpp"
#include "bpc/core/tensor.hpp"
#include "bpc/phase/params.hpp"
#include "bpc/skeleton/features.hpp"
#include "bpc/skeleton/rotation.hpp"
#include "bpc/skeleton/skeleton.hpp"

namespace bpc {
namespace phase {

/// Fewest frames a response measure accepts (the spectrum, the detrend and the cross-correlation need a few
/// samples; the frequency resolution is still only about fps / T, so short clips give coarse frequencies).
constexpr int kResponseMinFrames = 4;
/// Lowest frequency (Hz) the dominant-frequency peak may have: slower content is treated as drift, not as
/// the part's rhythm (a 6 s clip holds one cycle at 0.17 Hz).
constexpr double kResponseMinHz = 0.2;

namespace response_detail {
constexpr double kPi = 3.141592653589793;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// a / b, NaN when b is zero or either is not finite (a ratio of an undefined measure stays undefined).
inline double ratio(double a, double b) { return (b != 0 && std::isfinite(a) && std::isfinite(b)) ? a / b : kNaN; }

/// Wraps cycles into [-0.5, 0.5).
inline double wrap_cycles(double x) { return x - std::floor(x + 0.5); }

/// Parabolic interpolation of the peak of (ym, y0, yp) at offsets (-1, 0, 1): the peak's offset in [-0.5, 0.5].
inline double parabolic_offset(double ym, double y0, double yp) {
  const double den = ym - 2 * y0 + yp;
  return den < 0 ? std::clamp(0.5 * (ym - yp) / den, -0.5, 0.5) : 0.0;
}

inline void check_motion(const skel::Motion& m, const skel::Skeleton& s, const char* who) {
  m.validate();
  BPC_CHECK(m.n_joints == s.n_joints(), who, ": the motion has ", m.n_joints, " joints, the skeleton '", s.path, "' has ",
            s.n_joints());
  BPC_CHECK(m.n_frames >= kResponseMinFrames, who, ": the motion has ", m.n_frames, " frames, need at least ",
            kResponseMinFrames);
}

inline void check_pair(const skel::Motion& edited, const skel::Motion& unedited, const skel::Skeleton& s,
                       const char* who) {
  check_motion(edited, s, who);
  check_motion(unedited, s, who);
  BPC_CHECK(edited.n_frames == unedited.n_frames, who, ": the edited motion has ", edited.n_frames,
            " frames, the unedited one ", unedited.n_frames, " (compare motions of the same length)");
  BPC_CHECK(edited.fps == unedited.fps, who, ": the edited motion is at ", edited.fps, " fps, the unedited one at ",
            unedited.fps);
}

inline void check_part(const PhaseParams& p, int part, const char* who) {
  p.validate();
  BPC_CHECK(part >= 0 && part < p.n_parts, who, ": part index ", part, " outside [0, ", p.n_parts, ")");
}

inline void check_same_shape(const PhaseParams& a, const PhaseParams& b, const char* who) {
  a.validate();
  b.validate();
  BPC_CHECK(a.n_parts == b.n_parts && a.n_channels == b.n_channels && a.n_frames() == b.n_frames(), who,
            ": phase parameters of different shapes (", a.n_frames(), " frames x ", a.n_parts, " parts x ", a.n_channels,
            " channels vs ", b.n_frames(), " x ", b.n_parts, " x ", b.n_channels, ")");
}
}  // namespace response_detail

/// A skel::Motion holding only the global joint positions [T, J * 3] (metres; bpc::Motion::positions) at
/// `fps`: what the model-free measures read (rotations identity, offsets zero). Throws bpc::Error when the
/// column count is not a multiple of 3 or there are no frames.
inline skel::Motion positions_motion(const Mat& positions, double fps) {
  BPC_CHECK(positions.rows() > 0 && positions.cols() > 0 && positions.cols() % 3 == 0,
            "positions_motion: positions must be [T, J * 3], got [", positions.rows(), ", ", positions.cols(), "]");
  skel::Motion m(static_cast<int>(positions.rows()), static_cast<int>(positions.cols() / 3), fps);
  for (int t = 0; t < m.n_frames; ++t)
    for (int j = 0; j < m.n_joints; ++j)
      m.pos(t, j) = glm::dvec3(positions(t, 3 * j), positions(t, 3 * j + 1), positions(t, 3 * j + 2));
  return m;
}

/// Joint indices (skeleton order of skeleton.json "body_parts") of a part, alias or group name, in the
/// order of its parts. Throws bpc::Error "unknown body part ..." for other names.
inline std::vector<int> part_joints(const skel::Skeleton& s, const std::string& name) {
  std::vector<int> joints;
  const BodyParts parts = s.body_parts();  // a value: resolve() returns a reference into it
  for (int p : parts.resolve(name)) {
    const std::vector<int>& js = s.part_joints.at(s.part_order[p]);
    joints.insert(joints.end(), js.begin(), js.end());
  }
  return joints;
}

/// The end effector of one body part (a part, or an alias of one): its first joint whose name begins with
/// "Hand", "Foot" or "Head", else its last joint. Its trajectory carries the part's rhythm most clearly
/// (the largest excursion relative to the root), hence the frequency and lag measures read it.
inline int end_effector(const skel::Skeleton& s, const std::string& part) {
  const BodyParts parts = s.body_parts();
  const std::vector<int> idx = parts.resolve(part);
  BPC_CHECK(idx.size() == 1, "end_effector: '", part, "' names ", idx.size(), " body parts, give one");
  const std::vector<int>& js = s.part_joints.at(s.part_order[idx[0]]);
  for (int j : js)
    for (const char* prefix : {"Hand", "Foot", "Head"})
      if (s.names[j].rfind(prefix, 0) == 0) return j;
  return js.back();
}

/// Root-relative heading-frame positions r [T * J] (frame-major, metres): r_j[t] = Ry(psi[t])^T (p_j[t] -
/// p_0[t]), psi[t] = skel::heading of frame t. Removes the root's translation and turning, so that what
/// remains is the body's own motion (joint 0 is always at the origin).
inline std::vector<glm::dvec3> root_relative_positions(const skel::Motion& m, const skel::Skeleton& s) {
  response_detail::check_motion(m, s, "root_relative_positions");
  std::vector<glm::dvec3> r(m.positions.size());
  for (int t = 0; t < m.n_frames; ++t) {
    const glm::dmat3 hinv = glm::transpose(skel::rot_y(skel::heading(&m.pos(t, 0), s)));
    for (int j = 0; j < m.n_joints; ++j) r[static_cast<size_t>(t) * m.n_joints + j] = hinv * (m.pos(t, j) - m.pos(t, 0));
  }
  return r;
}

/// Model-free amplitude of a part, alias or group (metres): the sum over its joints of the standard
/// deviation of the root-relative position, sqrt(mean_t |r_j[t] - mean r_j|^2). Scaling a part's swing about
/// its mean pose by s scales this by s.
inline double part_amplitude(const skel::Motion& m, const skel::Skeleton& s, const std::string& part) {
  const std::vector<glm::dvec3> r = root_relative_positions(m, s);
  const int T = m.n_frames, J = m.n_joints;
  double sum = 0;
  for (int j : part_joints(s, part)) {
    glm::dvec3 mean(0.0);
    for (int t = 0; t < T; ++t) mean += r[static_cast<size_t>(t) * J + j];
    mean /= static_cast<double>(T);
    double var = 0;
    for (int t = 0; t < T; ++t) {
      const glm::dvec3 d = r[static_cast<size_t>(t) * J + j] - mean;
      var += glm::dot(d, d);
    }
    sum += std::sqrt(var / T);
  }
  return sum;
}

/// Dominant frequency (Hz) of one signal x [T] sampled at `fps`: the linear trend is removed, a Hann window
/// (numpy.hanning) applied, and the power spectrum evaluated on a zero-padded grid of n = max(1024, the power
/// of two >= 8 T) bins; the peak over [f_min, fps / 2] is refined by parabolic interpolation of log power.
/// NaN for a signal without power there (motionless). Throws bpc::Error for fewer than kResponseMinFrames
/// samples or a bad fps.
inline double dominant_frequency(const std::vector<double>& x, double fps, double f_min = kResponseMinHz) {
  const int T = static_cast<int>(x.size());
  BPC_CHECK(T >= kResponseMinFrames, "dominant_frequency: ", T, " samples, need at least ", kResponseMinFrames);
  BPC_CHECK(fps > 0 && std::isfinite(fps), "dominant_frequency: bad fps ", fps);
  // least-squares line a + b (t - tm)
  const double tm = 0.5 * (T - 1);
  double mx = 0, sxt = 0, stt = 0;
  for (int t = 0; t < T; ++t) mx += x[t];
  mx /= T;
  for (int t = 0; t < T; ++t) sxt += (x[t] - mx) * (t - tm), stt += (t - tm) * (t - tm);
  const double slope = sxt / stt;
  std::vector<double> y(T);
  for (int t = 0; t < T; ++t)
    y[t] = (x[t] - mx - slope * (t - tm)) * (0.5 - 0.5 * std::cos(2 * response_detail::kPi * t / (T - 1)));
  int n = 1024;
  while (n < 8 * T) n *= 2;
  const int k_max = n / 2;
  const double df = fps / n;
  std::vector<double> logp(k_max + 1);
  int best = -1;
  for (int k = 0; k <= k_max; ++k) {
    std::complex<double> acc(0.0, 0.0);
    const double w = -2 * response_detail::kPi * k / n;
    for (int t = 0; t < T; ++t) acc += y[t] * std::polar(1.0, w * t);
    const double p = std::norm(acc);
    logp[k] = p > 0 ? std::log(p) : -std::numeric_limits<double>::infinity();
    if (k * df >= f_min && p > 1e-20 && (best < 0 || logp[k] > logp[best])) best = k;
  }
  if (best < 0) return response_detail::kNaN;
  double delta = 0;
  if (best > 0 && best < k_max && std::isfinite(logp[best - 1]) && std::isfinite(logp[best + 1]))
    delta = response_detail::parabolic_offset(logp[best - 1], logp[best], logp[best + 1]);
  return (best + delta) * df;
}

/// Model-free dominant frequency (Hz) of one body part (a part or an alias): dominant_frequency of the
/// root-relative trajectory of the part's end_effector along its axis (x, y or z of the heading frame) of
/// largest variance, frequencies >= f_min. An F x f edit should multiply it by f. NaN for a motionless part.
inline double dominant_frequency(const skel::Motion& m, const skel::Skeleton& s, const std::string& part,
                                 double f_min = kResponseMinHz) {
  const int j = end_effector(s, part);
  const std::vector<glm::dvec3> r = root_relative_positions(m, s);
  const int T = m.n_frames, J = m.n_joints;
  int axis = 0;
  double best = -1;
  for (int a = 0; a < 3; ++a) {
    double mean = 0, var = 0;
    for (int t = 0; t < T; ++t) mean += r[static_cast<size_t>(t) * J + j][a];
    mean /= T;
    for (int t = 0; t < T; ++t) var += std::pow(r[static_cast<size_t>(t) * J + j][a] - mean, 2);
    if (var > best) best = var, axis = a;
  }
  std::vector<double> x(T);
  for (int t = 0; t < T; ++t) x[t] = r[static_cast<size_t>(t) * J + j][axis];
  return dominant_frequency(x, m.fps, f_min);
}

/// Model-free phase lag of one body part (cycles): the shift d (frames, sub-frame by parabolic interpolation)
/// that maximises the normalised cross-correlation c(d) = <e[t], u[t + d]> / (|e| |u|) over the overlapping
/// frames of the edited (e) and unedited (u) root-relative end-effector trajectories (3-D, each axis's mean
/// removed), searched over |d| <= half a period of the unedited part's dominant frequency f_u (at most T / 2
/// frames), converted to cycles as d f_u / fps. Positive = the edited part runs ahead (it reaches a pose
/// earlier than the unedited motion does), the sense of a positive S edit. NaN when f_u is (motionless part).
/// Throws bpc::Error for motions of different lengths or rates.
inline double response_lag(const skel::Motion& edited, const skel::Motion& unedited, const skel::Skeleton& s,
                           const std::string& part) {
  response_detail::check_pair(edited, unedited, s, "response_lag");
  const double fu = dominant_frequency(unedited, s, part);
  if (!std::isfinite(fu) || fu <= 0) return response_detail::kNaN;
  const int j = end_effector(s, part), T = edited.n_frames, J = edited.n_joints;
  auto centred = [&](const skel::Motion& m) {
    const std::vector<glm::dvec3> r = root_relative_positions(m, s);
    std::vector<glm::dvec3> x(T);
    glm::dvec3 mean(0.0);
    for (int t = 0; t < T; ++t) mean += x[t] = r[static_cast<size_t>(t) * J + j];
    for (auto& v : x) v -= mean / static_cast<double>(T);
    return x;
  };
  const std::vector<glm::dvec3> e = centred(edited), u = centred(unedited);
  const int D = std::max(1, std::min(static_cast<int>(std::ceil(0.5 * edited.fps / fu)), T / 2));
  std::vector<double> c(2 * D + 1, -2.0);
  int best = -1;
  for (int d = -D; d <= D; ++d) {
    double eu = 0, ee = 0, uu = 0;
    for (int t = std::max(0, -d); t < std::min(T, T - d); ++t) {
      eu += glm::dot(e[t], u[t + d]);
      ee += glm::dot(e[t], e[t]);
      uu += glm::dot(u[t + d], u[t + d]);
    }
    if (ee > 0 && uu > 0) c[d + D] = eu / std::sqrt(ee * uu);
    if (c[d + D] > -2.0 && (best < 0 || c[d + D] > c[best])) best = d + D;
  }
  if (best < 0) return response_detail::kNaN;
  double delta = 0;
  if (best > 0 && best < 2 * D && c[best - 1] > -2.0 && c[best + 1] > -2.0)
    delta = response_detail::parabolic_offset(c[best - 1], c[best], c[best + 1]);
  return (best - D + delta) * fu / edited.fps;
}

/// Change of every body part (skeleton part_order, metres): RMS over frames and the part's joints of
/// |r_edited - r_unedited| (root-relative, heading-frame positions). What an edit moved, part by part;
/// locality divides a non-edited part's change by the edited part's.
inline std::vector<double> part_changes(const skel::Motion& edited, const skel::Motion& unedited,
                                        const skel::Skeleton& s) {
  response_detail::check_pair(edited, unedited, s, "part_changes");
  const std::vector<glm::dvec3> re = root_relative_positions(edited, s), ru = root_relative_positions(unedited, s);
  const int T = edited.n_frames, J = edited.n_joints;
  std::vector<double> out;
  for (const std::string& p : s.part_order) {
    const std::vector<int>& js = s.part_joints.at(p);
    double sum = 0;
    for (int t = 0; t < T; ++t)
      for (int j : js) {
        const glm::dvec3 d = re[static_cast<size_t>(t) * J + j] - ru[static_cast<size_t>(t) * J + j];
        sum += glm::dot(d, d);
      }
    out.push_back(js.empty() ? 0.0 : std::sqrt(sum / (static_cast<double>(T) * js.size())));
  }
  return out;
}

/// Closed loop: mean of the extractor's amplitude A of part `part` (manifold order) over frames and
/// channels (A's units). Realized / commanded A ratios divide these.
inline double mean_amplitude(const PhaseParams& p, int part) {
  response_detail::check_part(p, part, "mean_amplitude");
  double sum = 0;
  for (int k = 0; k < p.n_channels; ++k) sum += p.A.col(p.col(part, k)).cast<double>().sum();
  return sum / (static_cast<double>(p.n_frames()) * p.n_channels);
}

/// The channel of part `part` with the largest mean A: the one whose phase is best defined (the phase of a
/// near-zero amplitude is noise), which the advance rate reads.
inline int strongest_channel(const PhaseParams& p, int part) {
  response_detail::check_part(p, part, "strongest_channel");
  int best = 0;
  for (int k = 1; k < p.n_channels; ++k)
    if (p.A.col(p.col(part, k)).cast<double>().mean() > p.A.col(p.col(part, best)).cast<double>().mean()) best = k;
  return best;
}

/// Closed loop: mean phase advance rate (Hz) of one (part, channel): fps / (2 pi) times the angle of
/// sum_t z[t+1] conj(z[t]), z = A exp(2 pi i S). The amplitude-weighted mean of the per-frame advance of S,
/// immune to S's wrapping; an F x f edit multiplies it by f. Needs at least 2 frames; NaN when every A is 0.
inline double phase_advance_rate(const PhaseParams& p, int part, int channel, double fps) {
  response_detail::check_part(p, part, "phase_advance_rate");
  BPC_CHECK(channel >= 0 && channel < p.n_channels, "phase_advance_rate: channel ", channel, " outside [0, ",
            p.n_channels, ")");
  BPC_CHECK(p.n_frames() >= 2, "phase_advance_rate: need at least 2 frames, got ", p.n_frames());
  const int c = p.col(part, channel);
  auto z = [&](int t) {
    return static_cast<double>(p.A(t, c)) * std::exp(std::complex<double>(0.0, 2 * response_detail::kPi * p.S(t, c)));
  };
  std::complex<double> acc(0.0, 0.0);
  for (int t = 0; t + 1 < p.n_frames(); ++t) acc += z(t + 1) * std::conj(z(t));
  if (std::abs(acc) == 0) return response_detail::kNaN;
  return std::arg(acc) / (2 * response_detail::kPi) * fps;
}

/// Closed loop: mean phase shift of part `part` (cycles in [-0.5, 0.5)): the circular mean over frames and
/// channels of S_edited - S_unedited (the angle of sum exp(2 pi i (S_e - S_u)) / 2 pi, so that shifts near
/// +-0.5 do not cancel). A S += s edit should give s (wrapped). Throws bpc::Error for parameters of
/// different shapes; NaN when the differences cancel exactly.
inline double mean_shift(const PhaseParams& edited, const PhaseParams& unedited, int part) {
  response_detail::check_same_shape(edited, unedited, "mean_shift");
  response_detail::check_part(edited, part, "mean_shift");
  std::complex<double> acc(0.0, 0.0);
  for (int k = 0; k < edited.n_channels; ++k)
    for (int t = 0; t < edited.n_frames(); ++t) {
      const int c = edited.col(part, k);
      acc += std::polar(1.0, 2 * response_detail::kPi * (static_cast<double>(edited.S(t, c)) - unedited.S(t, c)));
    }
  if (std::abs(acc) < 1e-12) return response_detail::kNaN;
  return response_detail::wrap_cycles(std::arg(acc) / (2 * response_detail::kPi));
}

/// The response of one body part to an edit. Ratios are edited / unedited (NaN where undefined);
/// "commanded" comes from the commanded parameters, "realized" from the edited motion.
struct PartResponse {
  std::string part;        ///< body part (manifold order name)
  bool edited = false;     ///< named (directly or through an alias / group) by an edit
  // closed loop (extractor)
  double a_unedited = 0;        ///< mean_amplitude of the unedited motion's parameters
  double a_commanded = 1;       ///< commanded A ratio (mean A commanded / unedited)
  double a_realized = 1;        ///< realized A ratio (mean A of the edited motion / unedited)
  int channel = 0;              ///< strongest_channel of the unedited parameters (advance rate)
  double rate_unedited = 0;     ///< phase_advance_rate of the unedited parameters (Hz)
  double rate_commanded = 1;    ///< commanded advance-rate ratio
  double rate_realized = 1;     ///< realized advance-rate ratio
  double shift_commanded = 0;   ///< mean_shift commanded - unedited (cycles)
  double shift_realized = 0;    ///< mean_shift edited - unedited (cycles)
  // model-free (joint positions)
  double amplitude_unedited = 0;  ///< part_amplitude of the unedited motion (m)
  double amplitude_ratio = 1;     ///< part_amplitude edited / unedited
  double frequency_unedited = 0;  ///< dominant_frequency of the unedited motion (Hz)
  double frequency_ratio = 1;     ///< dominant_frequency edited / unedited
  double lag = 0;                 ///< response_lag (cycles, positive = edited ahead)
  double change = 0;              ///< part_changes (m)
  double locality = 0;            ///< change / the edited parts' change (NaN for edited parts)
};

/// Every measure of this file for every body part (skeleton part_order = the parameters' manifold order).
/// `edited_parts`: manifold indices of the parts the edits name. `unedited`, `commanded`, `edited_params`:
/// the extractor's parameters of the unedited motion, those with the edits applied, and the extractor's
/// parameters of the edited motion (same shape). Locality of a non-edited part = its change / the RMS change
/// over the joints of all edited parts (NaN when nothing was edited or the edited parts did not change).
/// Throws bpc::Error for mismatched motions (frames, joints, fps), too-short motions, parameters of other
/// shapes or a part count other than the skeleton's, and edited-part indices out of range.
inline std::vector<PartResponse> measure_response(const skel::Motion& unedited, const skel::Motion& edited,
                                                  const PhaseParams& unedited_params, const PhaseParams& commanded,
                                                  const PhaseParams& edited_params, const skel::Skeleton& s,
                                                  const std::vector<int>& edited_parts) {
  using response_detail::ratio;
  response_detail::check_pair(edited, unedited, s, "measure_response");
  response_detail::check_same_shape(unedited_params, commanded, "measure_response (commanded)");
  response_detail::check_same_shape(unedited_params, edited_params, "measure_response (edited)");
  const int P = static_cast<int>(s.part_order.size());
  BPC_CHECK(unedited_params.n_parts == P, "measure_response: the parameters have ", unedited_params.n_parts,
            " parts, the skeleton ", P);
  std::vector<bool> is_edited(P, false);
  for (int q : edited_parts) {
    BPC_CHECK(q >= 0 && q < P, "measure_response: edited part index ", q, " outside [0, ", P, ")");
    is_edited[q] = true;
  }
  const std::vector<double> change = part_changes(edited, unedited, s);
  double sq = 0, n = 0;
  for (int q = 0; q < P; ++q)
    if (is_edited[q]) {
      const double nj = static_cast<double>(s.part_joints.at(s.part_order[q]).size());
      sq += change[q] * change[q] * nj, n += nj;
    }
  const double edited_change = n > 0 ? std::sqrt(sq / n) : 0.0;
  const double fps = unedited.fps;
  std::vector<PartResponse> out;
  for (int q = 0; q < P; ++q) {
    PartResponse r;
    r.part = s.part_order[q];
    r.edited = is_edited[q];
    r.a_unedited = mean_amplitude(unedited_params, q);
    r.a_commanded = ratio(mean_amplitude(commanded, q), r.a_unedited);
    r.a_realized = ratio(mean_amplitude(edited_params, q), r.a_unedited);
    r.channel = strongest_channel(unedited_params, q);
    r.rate_unedited = phase_advance_rate(unedited_params, q, r.channel, fps);
    r.rate_commanded = ratio(phase_advance_rate(commanded, q, r.channel, fps), r.rate_unedited);
    r.rate_realized = ratio(phase_advance_rate(edited_params, q, r.channel, fps), r.rate_unedited);
    r.shift_commanded = mean_shift(commanded, unedited_params, q);
    r.shift_realized = mean_shift(edited_params, unedited_params, q);
    r.amplitude_unedited = part_amplitude(unedited, s, r.part);
    r.amplitude_ratio = ratio(part_amplitude(edited, s, r.part), r.amplitude_unedited);
    r.frequency_unedited = dominant_frequency(unedited, s, r.part);
    r.frequency_ratio = ratio(dominant_frequency(edited, s, r.part), r.frequency_unedited);
    r.lag = response_lag(edited, unedited, s, r.part);
    r.change = change[q];
    r.locality = r.edited || edited_change <= 0 ? response_detail::kNaN : change[q] / edited_change;
    out.push_back(r);
  }
  return out;
}

}  // namespace phase
}  // namespace bpc
