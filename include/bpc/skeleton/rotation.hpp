// bpc/skeleton/rotation.hpp - rotation helpers in float64 (GLM), the C++ twins of tools/bpc_ref/features.py
// (rot_y, mat_to_6d, rot6d_to_mat, mat_to_quat, quat_to_mat, slerp) and tools/bpc_ref/bvh.py
// (euler_to_matrix, matrix_to_euler_zxy).
//
// Conventions: rotations act on column vectors; glm::dmat3 is column-major, so element (row r, column c) is
// m[c][r] (use at()). Quaternions are glm::dquat (w, x, y, z). 6D = the first two columns flattened
// [r00, r10, r20, r01, r11, r21].
#pragma once

#include <glm/glm.hpp>
#include <glm/gtc/quaternion.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "bpc/core/error.hpp"

namespace bpc {
namespace skel {

/// Element (row r, column c) of a glm matrix.
inline double at(const glm::dmat3& m, int r, int c) { return m[c][r]; }
/// Matrix from row-major values m[r][c].
inline glm::dmat3 mat_from_rows(double m00, double m01, double m02, double m10, double m11, double m12, double m20,
                                double m21, double m22) {
  return glm::dmat3(m00, m10, m20, m01, m11, m21, m02, m12, m22);  // glm takes columns
}

/// Rotation about +Y by `angle` radians: [[c, 0, s], [0, 1, 0], [-s, 0, c]] (maps +Z to (sin, 0, cos)).
inline glm::dmat3 rot_y(double angle) {
  const double c = std::cos(angle), s = std::sin(angle);
  return mat_from_rows(c, 0, s, 0, 1, 0, -s, 0, c);
}

/// Rotation about axis 'X', 'Y' or 'Z' by `angle` radians. Throws bpc::Error for another axis.
inline glm::dmat3 axis_rotation(char axis, double angle) {
  const double c = std::cos(angle), s = std::sin(angle);
  switch (axis) {
    case 'X': return mat_from_rows(1, 0, 0, 0, c, -s, 0, s, c);
    case 'Y': return mat_from_rows(c, 0, s, 0, 1, 0, -s, 0, c);
    case 'Z': return mat_from_rows(c, -s, 0, s, c, 0, 0, 0, 1);
    default: fail("bad rotation axis '", std::string(1, axis), "'");
  }
}

/// Rotation by `angle` radians about the unit vector `axis` (right-handed; Rodrigues' formula).
inline glm::dmat3 axis_angle(const glm::dvec3& axis, double angle) {
  const double c = std::cos(angle), s = std::sin(angle), k = 1.0 - c;
  const double x = axis.x, y = axis.y, z = axis.z;
  return mat_from_rows(c + x * x * k, x * y * k - z * s, x * z * k + y * s,   //
                       y * x * k + z * s, c + y * y * k, y * z * k - x * s,   //
                       z * x * k - y * s, z * y * k + x * s, c + z * z * k);
}

/// The smallest rotation that turns the direction of `from` into that of `to` (both non-zero; the identity
/// when they are parallel; about a perpendicular axis when they are opposite).
inline glm::dmat3 rotation_between(const glm::dvec3& from, const glm::dvec3& to) {
  const glm::dvec3 u = glm::normalize(from), v = glm::normalize(to);
  const glm::dvec3 c = glm::cross(u, v);
  const double sin_a = glm::length(c), cos_a = glm::dot(u, v);
  if (sin_a < 1e-12) {
    if (cos_a > 0) return glm::dmat3(1.0);
    const glm::dvec3 p = std::abs(u.x) < 0.9 ? glm::dvec3(1, 0, 0) : glm::dvec3(0, 1, 0);
    return axis_angle(glm::normalize(glm::cross(u, p)), M_PI);
  }
  return axis_angle(c / sin_a, std::atan2(sin_a, cos_a));
}

/// Euler angles in degrees for the axes of `order` (e.g. "ZXY") -> R = R_order[0] R_order[1] ... (the BVH
/// convention: intrinsic, in listed order).
inline glm::dmat3 euler_to_matrix(const double* degrees, const std::string& order) {
  glm::dmat3 r(1.0);
  for (size_t i = 0; i < order.size(); ++i) r = r * axis_rotation(order[i], degrees[i] * (3.141592653589793 / 180.0));
  return r;
}

/// Inverse of euler_to_matrix(.., "ZXY"): (z, x, y) in degrees, x in [-90, 90].
inline std::array<double, 3> matrix_to_euler_zxy(const glm::dmat3& R) {
  const double x = std::asin(std::clamp(at(R, 2, 1), -1.0, 1.0));
  const double z = std::atan2(-at(R, 0, 1), at(R, 1, 1));
  const double y = std::atan2(-at(R, 2, 0), at(R, 2, 2));
  const double k = 180.0 / 3.141592653589793;
  return {z * k, x * k, y * k};
}

/// First two columns, [r00, r10, r20, r01, r11, r21].
inline std::array<double, 6> mat_to_6d(const glm::dmat3& R) {
  return {R[0][0], R[0][1], R[0][2], R[1][0], R[1][1], R[1][2]};
}

/// 6D -> rotation by Gram-Schmidt (features.rot6d_to_mat): b1 = normalize(a1), b2 = normalize(a2 - (b1.a2) b1),
/// b3 = b1 x b2, R = [b1 b2 b3] (columns). normalize(v) = v / max(|v|, 1e-12) as torch.nn.functional.normalize.
template <class T>
glm::dmat3 rot6d_to_mat(const T* d6) {
  const glm::dvec3 a1(d6[0], d6[1], d6[2]), a2(d6[3], d6[4], d6[5]);
  auto normalize = [](const glm::dvec3& v) { return v / std::max(std::sqrt(glm::dot(v, v)), 1e-12); };
  const glm::dvec3 b1 = normalize(a1);
  const glm::dvec3 b2 = normalize(a2 - glm::dot(b1, a2) * b1);
  const glm::dvec3 b3 = glm::cross(b1, b2);
  return glm::dmat3(b1, b2, b3);
}

/// Rotation matrix -> unit quaternion (w, x, y, z), features.mat_to_quat: of the four branches (trace, m00, m11,
/// m22) the one with the largest candidate is used (first on ties), then normalised.
inline glm::dquat mat_to_quat(const glm::dmat3& R) {
  const double m00 = at(R, 0, 0), m11 = at(R, 1, 1), m22 = at(R, 2, 2), tr = m00 + m11 + m22;
  const double cand[4] = {tr, m00, m11, m22};
  int k = 0;
  for (int i = 1; i < 4; ++i)
    if (cand[i] > cand[k]) k = i;
  double w, x, y, z;
  if (k == 0) {
    const double s = std::sqrt(std::max(1.0 + tr, 1e-12)) * 2;
    w = 0.25 * s;
    x = (at(R, 2, 1) - at(R, 1, 2)) / s;
    y = (at(R, 0, 2) - at(R, 2, 0)) / s;
    z = (at(R, 1, 0) - at(R, 0, 1)) / s;
  } else if (k == 1) {
    const double s = std::sqrt(std::max(1.0 + m00 - m11 - m22, 1e-12)) * 2;
    w = (at(R, 2, 1) - at(R, 1, 2)) / s;
    x = 0.25 * s;
    y = (at(R, 0, 1) + at(R, 1, 0)) / s;
    z = (at(R, 0, 2) + at(R, 2, 0)) / s;
  } else if (k == 2) {
    const double s = std::sqrt(std::max(1.0 - m00 + m11 - m22, 1e-12)) * 2;
    w = (at(R, 0, 2) - at(R, 2, 0)) / s;
    x = (at(R, 0, 1) + at(R, 1, 0)) / s;
    y = 0.25 * s;
    z = (at(R, 1, 2) + at(R, 2, 1)) / s;
  } else {
    const double s = std::sqrt(std::max(1.0 - m00 - m11 + m22, 1e-12)) * 2;
    w = (at(R, 1, 0) - at(R, 0, 1)) / s;
    x = (at(R, 0, 2) + at(R, 2, 0)) / s;
    y = (at(R, 1, 2) + at(R, 2, 1)) / s;
    z = 0.25 * s;
  }
  const double n = std::sqrt(w * w + x * x + y * y + z * z);
  return glm::dquat(w / n, x / n, y / n, z / n);
}

/// Quaternion (normalised first) -> rotation matrix (features.quat_to_mat).
inline glm::dmat3 quat_to_mat(glm::dquat q) {
  const double n = std::sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
  const double w = q.w / n, x = q.x / n, y = q.y / n, z = q.z / n;
  return mat_from_rows(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),  //
                       2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),  //
                       2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y));
}

/// Shortest-path slerp (features.slerp): linear weights when sin(theta) < 1e-6; result normalised.
inline glm::dquat slerp(const glm::dquat& q0, glm::dquat q1, double t) {
  double d = q0.w * q1.w + q0.x * q1.x + q0.y * q1.y + q0.z * q1.z;
  if (d < 0) q1 = glm::dquat(-q1.w, -q1.x, -q1.y, -q1.z);
  d = std::min(std::abs(d), 1.0);
  const double theta = std::acos(d), s = std::sin(theta);
  const bool small = s < 1e-6;
  const double w0 = small ? 1 - t : std::sin((1 - t) * theta) / s;
  const double w1 = small ? t : std::sin(t * theta) / s;
  const double w = w0 * q0.w + w1 * q1.w, x = w0 * q0.x + w1 * q1.x, y = w0 * q0.y + w1 * q1.y,
               z = w0 * q0.z + w1 * q1.z;
  const double n = std::sqrt(w * w + x * x + y * y + z * z);
  return glm::dquat(w / n, x / n, y / n, z / n);
}

}  // namespace skel
}  // namespace bpc
