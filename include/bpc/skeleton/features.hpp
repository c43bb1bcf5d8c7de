// bpc/skeleton/features.hpp - motions and HumanML3D-style features on the bpc skeleton: the C++ twin of
// tools/bpc_ref/features.py (heading, canonicalize, motion_to_features, recover_root, recover_from_ric,
// features_to_local_rotations, fk).
//
// Features (one row per frame t = 0..T-2 of a T-frame motion; velocities use frames t and t+1), groups by
// name from skeleton.json:
//   root_rot_vel [1]      wrap(psi[t+1] - psi[t]) (radians per frame)
//   root_lin_vel_xz [2]   (Ry(psi[t+1])^T (root[t+1] - root[t]))[x, z] (metres per frame)
//   root_height [1]       root[t].y
//   ric [3 (J-1)]         Ry(psi[t])^T (p_j[t] - (root.x, 0, root.z)), joints 1..J-1
//   rot6d [6 (J-1)]       local rotations of joints 1..J-1 (world-aligned rest frames)
//   local_vel [3 J]       Ry(psi[t+1])^T (p_j[t+1] - p_j[t])
//   foot_contact [4]      |p_j[t+1] - p_j[t]|^2 < threshold
//   root_rot6d [6]        Ry(psi[t])^T G_Hips[t]
// psi = heading from the across vector (face_joints): facing = +Y x across, psi = atan2(facing.x, facing.z).
// The inverse (features -> motion) integrates psi and the root velocity from psi[0] = 0, root xz[0] = 0.
// All maths in float64; features are float32 Mats [T, D] (unnormalised).
#pragma once

#include <glm/glm.hpp>

#include <algorithm>
#include <cmath>
#include <vector>

#include "bpc/core/error.hpp"
#include "bpc/core/tensor.hpp"
#include "bpc/skeleton/rotation.hpp"
#include "bpc/skeleton/skeleton.hpp"

namespace bpc {
namespace skel {

/// A motion on the feature skeleton: global joint positions and local joint rotations per frame.
/// Rotations are in the world-aligned rest frames of skeleton.json, parent-relative; joint 0 (Hips) global.
struct Motion {
  double fps = 20;                    ///< frame rate
  int n_frames = 0;                   ///< T
  int n_joints = 0;                   ///< J
  std::vector<glm::dvec3> positions;  ///< [T * J] global positions, metres (frame-major)
  std::vector<glm::dmat3> rotations;  ///< [T * J] local rotations (joint 0 global)
  std::vector<glm::dvec3> offsets;    ///< [J] bone offsets used by FK (joint 0 unused: the root moves)

  Motion() = default;
  /// Zero positions, identity rotations, zero offsets.
  Motion(int frames, int joints, double rate)
      : fps(rate), n_frames(frames), n_joints(joints),
        positions(static_cast<size_t>(frames) * joints, glm::dvec3(0.0)),
        rotations(static_cast<size_t>(frames) * joints, glm::dmat3(1.0)), offsets(joints, glm::dvec3(0.0)) {}

  /// Position of joint j at frame t.
  glm::dvec3& pos(int t, int j) { return positions[static_cast<size_t>(t) * n_joints + j]; }
  const glm::dvec3& pos(int t, int j) const { return positions[static_cast<size_t>(t) * n_joints + j]; }
  /// Local rotation of joint j at frame t.
  glm::dmat3& rot(int t, int j) { return rotations[static_cast<size_t>(t) * n_joints + j]; }
  const glm::dmat3& rot(int t, int j) const { return rotations[static_cast<size_t>(t) * n_joints + j]; }

  /// Checks sizes and finiteness; throws bpc::Error.
  void validate() const {
    BPC_CHECK(n_frames > 0 && n_joints > 0, "motion: empty (", n_frames, " frames, ", n_joints, " joints)");
    BPC_CHECK(fps > 0 && std::isfinite(fps), "motion: bad fps ", fps);
    const size_t n = static_cast<size_t>(n_frames) * n_joints;
    BPC_CHECK(positions.size() == n && rotations.size() == n && offsets.size() == static_cast<size_t>(n_joints),
              "motion: ", positions.size(), " positions, ", rotations.size(), " rotations and ", offsets.size(),
              " offsets for ", n_frames, " frames x ", n_joints, " joints");
    for (size_t i = 0; i < n; ++i)
      BPC_CHECK(std::isfinite(positions[i].x + positions[i].y + positions[i].z), "motion: non-finite position at frame ",
                i / n_joints, ", joint ", i % n_joints);
  }
};

/// Heading psi (yaw about +Y, radians) of one frame of positions (`pos` points at J joints).
inline double heading(const glm::dvec3* pos, const Skeleton& s) {
  const glm::dvec3 across = (pos[s.face_joints[0]] - pos[s.face_joints[1]]) + (pos[s.face_joints[2]] - pos[s.face_joints[3]]);
  // facing = cross(+Y, across) = (across.z, 0, -across.x)
  return std::atan2(across.z, -across.x);
}

/// Forward kinematics: root positions [T] (joint 0 translation), local rotations [T * J] and offsets [J]
/// -> global positions [T * J]: p_j = p_parent + G_parent offset_j, G_j = G_parent R_j.
inline std::vector<glm::dvec3> fk(const std::vector<int>& parents, const std::vector<glm::dvec3>& root,
                                  const std::vector<glm::dmat3>& rotations, const std::vector<glm::dvec3>& offsets) {
  const int J = static_cast<int>(parents.size()), T = static_cast<int>(root.size());
  BPC_CHECK(rotations.size() == static_cast<size_t>(T) * J && offsets.size() == static_cast<size_t>(J),
            "fk: sizes do not match (", T, " frames, ", J, " joints)");
  std::vector<glm::dvec3> pos(static_cast<size_t>(T) * J);
  std::vector<glm::dmat3> glob(J);
  for (int t = 0; t < T; ++t) {
    for (int j = 0; j < J; ++j) {
      const size_t i = static_cast<size_t>(t) * J + j;
      const int p = parents[j];
      if (p < 0) {
        pos[i] = root[t];
        glob[j] = rotations[i];
      } else {
        BPC_CHECK(p < j, "fk: joints must be ordered parents first");
        pos[i] = pos[static_cast<size_t>(t) * J + p] + glob[p] * offsets[j];
        glob[j] = glob[p] * rotations[i];
      }
    }
  }
  return pos;
}

/// The positions [T * J] that FK gives from m's root positions (joint 0), rotations and offsets.
inline std::vector<glm::dvec3> fk_positions(const Motion& m, const Skeleton& s) {
  std::vector<glm::dvec3> root(m.n_frames);
  for (int t = 0; t < m.n_frames; ++t) root[t] = m.pos(t, 0);
  return fk(s.parents, root, m.rotations, m.offsets);
}

/// Recomputes m.positions by FK from its root positions (joint 0), rotations and offsets.
inline void fk_in_place(Motion& m, const Skeleton& s) { m.positions = fk_positions(m, s); }

/// Canonicalisation (features.canonicalize): lowest contact-joint y over the clip -> 0, frame-0 root xz ->
/// origin, frame-0 heading -> +Z (positions and the global Hips rotation turned by Ry(-psi0)). In place.
inline void canonicalize(Motion& m, const Skeleton& s) {
  const int T = m.n_frames, J = m.n_joints;
  double floor_y = INFINITY;
  for (int t = 0; t < T; ++t)
    for (int j : s.contact_joints) floor_y = std::min(floor_y, m.pos(t, j).y);
  const double x0 = m.pos(0, 0).x, z0 = m.pos(0, 0).z;
  for (auto& p : m.positions) {
    p.y -= floor_y;
    p.x -= x0;
    p.z -= z0;
  }
  const glm::dmat3 rinv = rot_y(-heading(&m.pos(0, 0), s));
  for (auto& p : m.positions) p = rinv * p;
  for (int t = 0; t < T; ++t) m.rot(t, 0) = rinv * m.rot(t, 0);
  (void)J;
}

namespace detail {
// numpy's floor remainder: (x % m) with the sign of m
inline double py_mod(double x, double m) {
  double r = std::fmod(x, m);
  if (r != 0 && ((r < 0) != (m < 0))) r += m;
  return r;
}
inline void check_features(const Mat& f, const Skeleton& s, const char* who) {
  BPC_CHECK(f.cols() == s.feature_dim(), who, ": features have ", f.cols(), " channels, the skeleton has ", s.feature_dim());
  BPC_CHECK(f.rows() >= 1, who, ": no frames");
  BPC_CHECK(f.allFinite(), who, ": non-finite feature values");
}
}  // namespace detail

/// Motion (T >= 2 frames, joints in skeleton order) -> features [T-1, D] (features.motion_to_features);
/// canonicalises a copy first unless `canonical` is false. Throws bpc::Error for fewer than 2 frames or
/// a motion that does not fit the skeleton.
inline Mat motion_to_features(const Motion& motion, const Skeleton& s, bool canonical = true) {
  motion.validate();
  BPC_CHECK(motion.n_frames >= 2, "motion_to_features: need at least 2 frames, got ", motion.n_frames);
  BPC_CHECK(motion.n_joints == s.n_joints(), "motion_to_features: the motion has ", motion.n_joints,
            " joints, the skeleton ", s.n_joints());
  Motion m = motion;
  if (canonical) canonicalize(m, s);
  const int T = m.n_frames, J = m.n_joints;
  const FeatureLayout& L = s.layout;
  const int c_rv = L.at("root_rot_vel").start, c_lv = L.at("root_lin_vel_xz").start, c_h = L.at("root_height").start,
            c_ric = L.at("ric").start, c_r6 = L.at("rot6d").start, c_vel = L.at("local_vel").start,
            c_fc = L.at("foot_contact").start, c_r0 = L.at("root_rot6d").start;
  std::vector<double> psi(T);
  std::vector<glm::dmat3> hinv(T);
  for (int t = 0; t < T; ++t) {
    psi[t] = heading(&m.pos(t, 0), s);
    hinv[t] = glm::transpose(rot_y(psi[t]));
  }
  const double pi = 3.141592653589793;
  Mat F = Mat::Zero(T - 1, s.feature_dim());
  for (int t = 0; t + 1 < T; ++t) {
    const double dpsi = psi[t + 1] - psi[t];
    F(t, c_rv) = static_cast<float>(detail::py_mod(dpsi + pi, 2 * pi) - pi);
    const glm::dvec3 root = m.pos(t, 0), root1 = m.pos(t + 1, 0);
    const glm::dvec3 v = hinv[t + 1] * (root1 - root);
    F(t, c_lv) = static_cast<float>(v.x);
    F(t, c_lv + 1) = static_cast<float>(v.z);
    F(t, c_h) = static_cast<float>(root.y);
    for (int j = 1; j < J; ++j) {
      const glm::dvec3 rel = m.pos(t, j) - glm::dvec3(root.x, 0.0, root.z);
      const glm::dvec3 r = hinv[t] * rel;
      for (int a = 0; a < 3; ++a) F(t, c_ric + 3 * (j - 1) + a) = static_cast<float>(r[a]);
      const auto d6 = mat_to_6d(m.rot(t, j));
      for (int a = 0; a < 6; ++a) F(t, c_r6 + 6 * (j - 1) + a) = static_cast<float>(d6[a]);
    }
    for (int j = 0; j < J; ++j) {
      const glm::dvec3 lv = hinv[t + 1] * (m.pos(t + 1, j) - m.pos(t, j));
      for (int a = 0; a < 3; ++a) F(t, c_vel + 3 * j + a) = static_cast<float>(lv[a]);
    }
    for (size_t c = 0; c < s.contact_joints.size(); ++c) {
      const glm::dvec3 d = m.pos(t + 1, s.contact_joints[c]) - m.pos(t, s.contact_joints[c]);
      F(t, c_fc + static_cast<int>(c)) = (d.x * d.x + d.y * d.y + d.z * d.z) < s.contact_threshold ? 1.0f : 0.0f;
    }
    const auto r0 = mat_to_6d(hinv[t] * m.rot(t, 0));
    for (int a = 0; a < 6; ++a) F(t, c_r0 + a) = static_cast<float>(r0[a]);
  }
  return F;
}

/// features [T, D] -> heading psi [T] and root position [T] (features.recover_root): psi[0] = 0,
/// psi[t] = sum of root_rot_vel[0..t-1]; root xz integrates Ry(psi[t]) (vx, 0, vz)[t-1]; root y = root_height[t].
inline void recover_root(const Mat& f, const Skeleton& s, std::vector<double>& psi, std::vector<glm::dvec3>& root) {
  detail::check_features(f, s, "recover_root");
  const int T = static_cast<int>(f.rows());
  const int c_rv = s.layout.at("root_rot_vel").start, c_lv = s.layout.at("root_lin_vel_xz").start,
            c_h = s.layout.at("root_height").start;
  psi.assign(T, 0.0);
  root.assign(T, glm::dvec3(0.0));
  for (int t = 1; t < T; ++t) psi[t] = psi[t - 1] + static_cast<double>(f(t - 1, c_rv));
  glm::dvec3 acc(0.0);
  for (int t = 0; t < T; ++t) {
    if (t > 0) acc += rot_y(psi[t]) * glm::dvec3(f(t - 1, c_lv), 0.0, f(t - 1, c_lv + 1));
    root[t] = glm::dvec3(acc.x, static_cast<double>(f(t, c_h)), acc.z);
  }
}

/// features [T, D] -> global joint positions [T * J] (features.recover_from_ric): joint 0 = recovered root,
/// joint j = Ry(psi) ric_j + (root.x, 0, root.z).
inline std::vector<glm::dvec3> recover_from_ric(const Mat& f, const Skeleton& s) {
  std::vector<double> psi;
  std::vector<glm::dvec3> root;
  recover_root(f, s, psi, root);
  const int T = static_cast<int>(f.rows()), J = s.n_joints(), c_ric = s.layout.at("ric").start;
  std::vector<glm::dvec3> pos(static_cast<size_t>(T) * J);
  for (int t = 0; t < T; ++t) {
    const glm::dmat3 h = rot_y(psi[t]);
    pos[static_cast<size_t>(t) * J] = root[t];
    for (int j = 1; j < J; ++j) {
      const int c = c_ric + 3 * (j - 1);
      pos[static_cast<size_t>(t) * J + j] = h * glm::dvec3(f(t, c), f(t, c + 1), f(t, c + 2)) + glm::dvec3(root[t].x, 0.0, root[t].z);
    }
  }
  return pos;
}

/// features [T, D] -> local rotations [T * J] (features.features_to_local_rotations): joints 1.. from rot6d by
/// Gram-Schmidt; joint 0 = Ry(psi) GS(root_rot6d) (global).
inline std::vector<glm::dmat3> features_to_local_rotations(const Mat& f, const Skeleton& s) {
  std::vector<double> psi;
  std::vector<glm::dvec3> root;
  recover_root(f, s, psi, root);
  const int T = static_cast<int>(f.rows()), J = s.n_joints();
  const int c_r6 = s.layout.at("rot6d").start, c_r0 = s.layout.at("root_rot6d").start;
  std::vector<glm::dmat3> rot(static_cast<size_t>(T) * J);
  for (int t = 0; t < T; ++t) {
    const float* row = f.data() + static_cast<Eigen::Index>(t) * f.cols();
    rot[static_cast<size_t>(t) * J] = rot_y(psi[t]) * rot6d_to_mat(row + c_r0);
    for (int j = 1; j < J; ++j) rot[static_cast<size_t>(t) * J + j] = rot6d_to_mat(row + c_r6 + 6 * (j - 1));
  }
  return rot;
}

/// Foot contacts of the features: [T * n_contact] flags (value > 0.5), joints as skeleton.contact_joints.
inline std::vector<bool> foot_contacts(const Mat& f, const Skeleton& s) {
  detail::check_features(f, s, "foot_contacts");
  const FeatureSlice& g = s.layout.at("foot_contact");
  std::vector<bool> c;
  c.reserve(static_cast<size_t>(f.rows()) * g.size());
  for (Eigen::Index t = 0; t < f.rows(); ++t)
    for (int k = g.start; k < g.end; ++k) c.push_back(f(t, k) > 0.5f);
  return c;
}

/// features [T, D] -> Motion of T frames: positions from recover_from_ric, rotations from
/// features_to_local_rotations, offsets = skeleton offsets, fps = skeleton fps. (Positions come from the
/// ric features, not from FK of the rotations; for generated motion the two agree only approximately.)
inline Motion features_to_motion(const Mat& f, const Skeleton& s) {
  Motion m;
  m.fps = s.fps;
  m.n_frames = static_cast<int>(f.rows());
  m.n_joints = s.n_joints();
  m.positions = recover_from_ric(f, s);
  m.rotations = features_to_local_rotations(f, s);
  m.offsets = s.offsets;
  return m;
}

}  // namespace skel
}  // namespace bpc
