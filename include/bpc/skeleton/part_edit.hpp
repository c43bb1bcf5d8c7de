// bpc/skeleton/part_edit.hpp - kinematic body-part edits of a motion's features: the joint-space counterpart of
// a phase edit (amplitude, frequency, shift of one part), applied to the motion itself instead of asking the
// Phase ControlNet to generate it (docs/pipeline.md, "Edit modes").
//
// The motion is the features [T, D] (unnormalised) of one clip. The edited joints' local rotations change:
//   A x g: every deviation from the joint's mean rotation is scaled by g (geodesically: q' = m exp(g log(m^-1 q)))
//   F x f: the joints follow a retimed clock, tau(t) = tau(t-1) + rate(t) with rate = f (slerp between frames)
//   S + k: the joints show at frame t what they did at t + k frames
// Beyond the clip's ends the clock is continued periodically with the part's period (whole cycles back), or
// held at the end frame when the part has no period that fits the clip; so a T-frame motion stays T frames.
// Joint 0 (Hips) takes part through its tilt relative to the heading (root_rot6d) and the root height (the
// pelvis bob), both only when the edit names it (the trunk); the heading itself never changes. When both legs
// are edited the root's horizontal velocity follows them (A: the stride scales with the swing; F / S: the body
// travels on the legs' clock), so the feet stay where they plant.
//
// Everything the edit does not touch keeps its feature values exactly: the rotations of the other joints, and
// the positions (ric) and velocities of every joint that neither moves with the edited joints (descendants,
// FK) nor with the root. The changed joints' positions and velocities are the originals plus the FK change
// (so the generated motion's own small inconsistencies between rotations and positions are kept, not
// re-derived); an edited foot's contact flags follow its clock (F, S) or stay (A).
//
// Edits of the whole body (every joint) in F or S retime every feature row instead (velocities scaled by the
// rate), heading and root included.
#pragma once

#include <glm/glm.hpp>
#include <glm/gtc/quaternion.hpp>

#include <algorithm>
#include <cmath>
#include <set>
#include <vector>

#include "bpc/core/error.hpp"
#include "bpc/core/tensor.hpp"
#include "bpc/skeleton/features.hpp"
#include "bpc/skeleton/rotation.hpp"
#include "bpc/skeleton/skeleton.hpp"

namespace bpc {
namespace skel {

/// One kinematic edit of a set of joints (see the file comment).
struct PartEdit {
  std::vector<int> joints;     ///< joints whose motion changes (0 = the pelvis tilt and the root height)
  char kind = 'A';             ///< 'A' (value: gain on the rotations' deviation), 'F' (value: clock rate), 'S' (value: frames)
  double value = 1.0;
  std::vector<double> weight;  ///< [T] per-frame weight in [0, 1] (phase::edit_weights); empty = 1 everywhere
  bool root_follows = false;   ///< the root's horizontal velocity follows the joints (both legs edited)
  double period = 0;           ///< frames per cycle of the part, for the periodic continuation (<= 0: hold the ends)
};

namespace detail {

inline glm::dquat qmul(const glm::dquat& a, const glm::dquat& b) {
  return glm::dquat(a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z, a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
                    a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x, a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w);
}
inline glm::dquat qconj(const glm::dquat& q) { return glm::dquat(q.w, -q.x, -q.y, -q.z); }
/// Unit quaternion -> axis * half angle (shortest path).
inline glm::dvec3 qlog(glm::dquat q) {
  if (q.w < 0) q = glm::dquat(-q.w, -q.x, -q.y, -q.z);
  const glm::dvec3 v(q.x, q.y, q.z);
  const double n = glm::length(v);
  return n > 1e-12 ? v * (std::atan2(n, q.w) / n) : v;
}
inline glm::dquat qexp(const glm::dvec3& r) {
  const double n = glm::length(r);
  const double s = n > 1e-12 ? std::sin(n) / n : 1.0;
  return glm::dquat(std::cos(n), r.x * s, r.y * s, r.z * s);
}
/// Sign-aligned normalised mean of unit quaternions (fine for the spread of one joint over a clip).
inline glm::dquat mean_rotation(const std::vector<glm::dquat>& q) {
  const glm::dquat ref = q[q.size() / 2];
  glm::dquat m(0, 0, 0, 0);
  for (const auto& x : q) {
    const double d = x.w * ref.w + x.x * ref.x + x.y * ref.y + x.z * ref.z;
    const double s = d < 0 ? -1.0 : 1.0;
    m = glm::dquat(m.w + s * x.w, m.x + s * x.x, m.y + s * x.y, m.z + s * x.z);
  }
  const double n = std::sqrt(m.w * m.w + m.x * m.x + m.y * m.y + m.z * m.z);
  return n > 1e-12 ? glm::dquat(m.w / n, m.x / n, m.y / n, m.z / n) : ref;
}

/// The whole period near `p0` frames at which the joints' rotations best repeat at both ends of the clip: the
/// P in [0.75 p0, 1.25 p0] minimising the squared difference of the rotation matrices between the first and the
/// last few frames and those one period later / earlier (the continuation beyond the clip jumps back or forward
/// by P, so that is where the motion must match). p0 itself when no such P fits the clip.
inline double refine_period(const std::vector<glm::dmat3>& rot, int T, int J, const std::vector<int>& joints, double p0) {
  const int w = std::max(1, std::min(5, T / 8));
  const int lo = std::max(2, static_cast<int>(std::floor(0.75 * p0)));
  const int hi = std::min(T - 1 - w, static_cast<int>(std::ceil(1.25 * p0)));
  auto dist = [&](int a, int b) {
    double d = 0;
    for (int j : joints)
      for (int c = 0; c < 3; ++c) {
        const glm::dvec3 x = rot[static_cast<size_t>(a) * J + j][c] - rot[static_cast<size_t>(b) * J + j][c];
        d += glm::dot(x, x);
      }
    return d;
  };
  double best = p0, best_cost = INFINITY;
  for (int P = lo; P <= hi; ++P) {
    double cost = 0;
    for (int k = 0; k < w; ++k) cost += dist(T - 1 - k, T - 1 - k - P) + dist(k, k + P);
    if (cost < best_cost) best_cost = cost, best = P;
  }
  return best;
}

/// The clock of an F / S edit: source time tau(t) per output frame, mapped into [0, T - 1] (periodically, or
/// held at the ends).
inline std::vector<double> edit_clock(const PartEdit& e, int T) {
  std::vector<double> tau(T);
  auto w = [&](int t) { return e.weight.empty() ? 1.0 : e.weight[static_cast<size_t>(t)]; };
  if (e.kind == 'F') {
    tau[0] = 0;
    for (int t = 1; t < T; ++t) tau[t] = tau[t - 1] + 1.0 + w(t) * (e.value - 1.0);
  } else {
    for (int t = 0; t < T; ++t) tau[t] = t + w(t) * e.value;
  }
  const double last = T - 1;
  const bool periodic = e.period >= 2 && e.period <= last;
  for (double& x : tau) {
    if (periodic) {
      if (x > last) x -= e.period * std::ceil((x - last) / e.period);
      if (x < 0) x += e.period * std::ceil(-x / e.period);
    }
    x = std::min(std::max(x, 0.0), last);
  }
  return tau;
}

/// Feature rows [T, D] sampled at fractional times: linear between rows (the 6D rotations are
/// re-orthonormalised when read), foot contacts from the nearer row; `rate` [T] scales the velocity channels.
inline Mat resample_rows(const Mat& f, const Skeleton& s, const std::vector<double>& tau, const std::vector<double>& rate) {
  const int T = static_cast<int>(f.rows());
  Mat out(T, f.cols());
  const FeatureSlice& fc = s.layout.at("foot_contact");
  std::vector<int> velocity_cols;
  for (const char* g : {"root_rot_vel", "root_lin_vel_xz", "local_vel"})
    for (int c = s.layout.at(g).start; c < s.layout.at(g).end; ++c) velocity_cols.push_back(c);
  for (int t = 0; t < T; ++t) {
    const int i0 = static_cast<int>(std::floor(tau[t])), i1 = std::min(i0 + 1, T - 1);
    const float a = static_cast<float>(tau[t] - i0);
    out.row(t) = (1.0f - a) * f.row(i0) + a * f.row(i1);
    for (int c = fc.start; c < fc.end; ++c) out(t, c) = a < 0.5f ? f(i0, c) : f(i1, c);
    for (int c : velocity_cols) out(t, c) *= static_cast<float>(rate[t]);
  }
  return out;
}

}  // namespace detail

/// The features [T, D] of `features` with one kinematic edit applied (file comment). T >= 2. Throws
/// bpc::Error for features that do not fit the skeleton, a joint outside it, an unknown kind, a non-finite
/// value, a negative A gain or F rate, or a weight vector of the wrong length.
inline Mat apply_part_edit(const Mat& features, const Skeleton& s, const PartEdit& e) {
  detail::check_features(features, s, "part edit");
  const int T = static_cast<int>(features.rows()), J = s.n_joints();
  BPC_CHECK(T >= 2, "part edit: the motion has ", T, " frame(s), an edit needs at least 2");
  BPC_CHECK(e.kind == 'A' || e.kind == 'F' || e.kind == 'S', "part edit: unknown kind '", e.kind, "' (A, F or S)");
  BPC_CHECK(std::isfinite(e.value), "part edit: non-finite value");
  BPC_CHECK(e.kind == 'S' || e.value >= 0, "part edit: ", e.kind, " scale ", e.value, " is negative");
  BPC_CHECK(e.weight.empty() || e.weight.size() == static_cast<size_t>(T), "part edit: ", e.weight.size(),
            " frame weights for a motion of ", T, " frames");
  BPC_CHECK(!e.joints.empty(), "part edit: no joints");
  std::set<int> edited;
  for (int j : e.joints) {
    BPC_CHECK(j >= 0 && j < J, "part edit: joint ", j, " outside the skeleton's ", J, " joints");
    edited.insert(j);
  }
  auto w = [&](int t) { return e.weight.empty() ? 1.0 : e.weight[static_cast<size_t>(t)]; };
  const bool pelvis = edited.count(0) != 0;

  // The whole body on another clock (or shifted): every row retimed, heading and root included.
  if (e.kind != 'A' && static_cast<int>(edited.size()) == J) {
    const std::vector<double> tau = detail::edit_clock(e, T);
    std::vector<double> rate(T, 1.0);
    for (int t = 0; t < T; ++t) rate[t] = e.kind == 'F' ? 1.0 + w(t) * (e.value - 1.0) : 1.0;
    return detail::resample_rows(features, s, tau, rate);
  }

  const FeatureLayout& L = s.layout;
  const int c_rv = L.at("root_rot_vel").start, c_lv = L.at("root_lin_vel_xz").start, c_h = L.at("root_height").start,
            c_ric = L.at("ric").start, c_r6 = L.at("rot6d").start, c_vel = L.at("local_vel").start,
            c_fc = L.at("foot_contact").start, c_r0 = L.at("root_rot6d").start;
  std::vector<double> psi;
  std::vector<glm::dvec3> root;
  recover_root(features, s, psi, root);
  const std::vector<glm::dmat3> rot = features_to_local_rotations(features, s);
  // joint 0's share: its tilt in the heading frame (what root_rot6d holds)
  auto tilt = [&](int t) { return rot6d_to_mat(features.data() + static_cast<Eigen::Index>(t) * features.cols() + c_r0); };

  // The edited joints' new local rotations (joint 0: the new tilt) and root height.
  std::vector<glm::dmat3> rot_new = rot;
  std::vector<glm::dmat3> tilt_new(T);
  for (int t = 0; t < T; ++t) tilt_new[t] = tilt(t);
  std::vector<double> height(T), height_new(T);
  for (int t = 0; t < T; ++t) height[t] = height_new[t] = features(t, c_h);
  Mat f = features;
  std::vector<double> tau, rate(T, 1.0);
  if (e.kind != 'A') {
    PartEdit clock = e;
    std::vector<int> limb;  // the period is refined on the joints with local rotations (not the pelvis tilt)
    for (int j : edited)
      if (j != 0) limb.push_back(j);
    if (e.period >= 2 && !limb.empty()) clock.period = detail::refine_period(rot, T, J, limb, e.period);
    tau = detail::edit_clock(clock, T);
    if (e.kind == 'F')
      for (int t = 0; t < T; ++t) rate[t] = 1.0 + w(t) * (e.value - 1.0);
  }
  for (int j : edited) {
    std::vector<glm::dquat> q(T);
    for (int t = 0; t < T; ++t) q[t] = mat_to_quat(j == 0 ? tilt(t) : rot[static_cast<size_t>(t) * J + j]);
    std::vector<glm::dquat> qn(T);
    if (e.kind == 'A') {
      const glm::dquat m = detail::mean_rotation(q), mi = detail::qconj(m);
      for (int t = 0; t < T; ++t) {
        const double g = 1.0 + w(t) * (e.value - 1.0);
        qn[t] = detail::qmul(m, detail::qexp(g * detail::qlog(detail::qmul(mi, q[t]))));
      }
    } else {
      for (int t = 0; t < T; ++t) {
        const int i0 = static_cast<int>(std::floor(tau[t])), i1 = std::min(i0 + 1, T - 1);
        qn[t] = slerp(q[i0], q[i1], tau[t] - i0);
      }
    }
    for (int t = 0; t < T; ++t) {
      if (j == 0)
        tilt_new[t] = quat_to_mat(qn[t]);
      else
        rot_new[static_cast<size_t>(t) * J + j] = quat_to_mat(qn[t]);
    }
  }
  if (pelvis) {  // the pelvis bob goes with the trunk
    if (e.kind == 'A') {
      double mean = 0;
      for (double h : height) mean += h / T;
      for (int t = 0; t < T; ++t) height_new[t] = mean + (1.0 + w(t) * (e.value - 1.0)) * (height[t] - mean);
    } else {
      for (int t = 0; t < T; ++t) {
        const int i0 = static_cast<int>(std::floor(tau[t])), i1 = std::min(i0 + 1, T - 1);
        const double a = tau[t] - i0;
        height_new[t] = (1 - a) * height[i0] + a * height[i1];
      }
    }
  }
  // The root's horizontal velocity (heading frame, metres per frame) when it follows the legs.
  std::vector<glm::dvec2> dlin(T, glm::dvec2(0.0));
  if (e.root_follows) {
    for (int t = 0; t < T; ++t) {
      const glm::dvec2 v0(features(t, c_lv), features(t, c_lv + 1));
      glm::dvec2 v1;
      if (e.kind == 'A') {
        v1 = v0 * (1.0 + w(t) * (e.value - 1.0));
      } else {
        const int i0 = static_cast<int>(std::floor(tau[t])), i1 = std::min(i0 + 1, T - 1);
        const double a = tau[t] - i0;
        v1 = rate[t] * ((1 - a) * glm::dvec2(features(i0, c_lv), features(i0, c_lv + 1)) +
                        a * glm::dvec2(features(i1, c_lv), features(i1, c_lv + 1)));
      }
      dlin[t] = v1 - v0;
      f(t, c_lv) = static_cast<float>(v1.x);
      f(t, c_lv + 1) = static_cast<float>(v1.y);
    }
  }

  // FK change of every joint (world frame, root at (0, height, 0) so that only root-relative motion counts).
  std::vector<glm::dvec3> r0(T), r1(T);
  for (int t = 0; t < T; ++t) {
    r0[t] = glm::dvec3(0.0, height[t], 0.0);
    r1[t] = glm::dvec3(0.0, height_new[t], 0.0);
    if (pelvis) rot_new[static_cast<size_t>(t) * J] = rot_y(psi[t]) * tilt_new[t];
  }
  const std::vector<glm::dvec3> p0 = fk(s.parents, r0, rot, s.offsets), p1 = fk(s.parents, r1, rot_new, s.offsets);
  std::vector<bool> moved(J, false);
  for (int j = 0; j < J; ++j)
    for (int t = 0; t < T && !moved[j]; ++t) moved[j] = p1[static_cast<size_t>(t) * J + j] != p0[static_cast<size_t>(t) * J + j];
  auto delta = [&](int t, int j) {
    if (t < T) return p1[static_cast<size_t>(t) * J + j] - p0[static_cast<size_t>(t) * J + j];
    return 2.0 * (p1[static_cast<size_t>(T - 1) * J + j] - p0[static_cast<size_t>(T - 1) * J + j]) -
           (p1[static_cast<size_t>(T - 2) * J + j] - p0[static_cast<size_t>(T - 2) * J + j]);  // extrapolated
  };
  for (int t = 0; t < T; ++t) {
    const glm::dmat3 hinv = glm::transpose(rot_y(psi[t]));
    const double psi1 = t + 1 < T ? psi[t + 1] : psi[t] + features(t, c_rv);
    const glm::dmat3 hinv1 = glm::transpose(rot_y(psi1));
    f(t, c_h) = static_cast<float>(height_new[t]);
    for (int j : edited) {
      if (j == 0) {
        const auto d6 = mat_to_6d(tilt_new[t]);
        for (int a = 0; a < 6; ++a) f(t, c_r0 + a) = static_cast<float>(d6[a]);
      } else {
        const auto d6 = mat_to_6d(rot_new[static_cast<size_t>(t) * J + j]);
        for (int a = 0; a < 6; ++a) f(t, c_r6 + 6 * (j - 1) + a) = static_cast<float>(d6[a]);
      }
    }
    for (int j = 0; j < J; ++j) {
      if (!moved[j] && !e.root_follows) continue;
      const glm::dvec3 d = delta(t, j), dv = delta(t + 1, j) - d;
      if (j > 0) {
        const glm::dvec3 r = hinv * d;
        for (int a = 0; a < 3; ++a) f(t, c_ric + 3 * (j - 1) + a) += static_cast<float>(r[a]);
      }
      const glm::dvec3 v = hinv1 * dv + glm::dvec3(dlin[t].x, 0.0, dlin[t].y);
      for (int a = 0; a < 3; ++a) f(t, c_vel + 3 * j + a) += static_cast<float>(v[a]);
    }
    // Foot contacts: an edited foot's stance phases follow its clock (F, S; the nearer source frame); with A
    // they stay where they were. Not re-thresholded from the new velocity: the foot lock pins the feet by these
    // flags, and flags of another origin than the unedited motion's would change the travel by themselves.
    if (e.kind != 'A')
      for (size_t c = 0; c < s.contact_joints.size(); ++c)
        if (edited.count(s.contact_joints[c])) {
          const int src = std::min(static_cast<int>(std::lround(tau[t])), T - 1);
          f(t, c_fc + static_cast<int>(c)) = features(src, c_fc + static_cast<int>(c));
        }
  }
  return f;
}

}  // namespace skel
}  // namespace bpc
