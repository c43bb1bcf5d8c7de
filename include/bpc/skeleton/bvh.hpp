// bpc/skeleton/bvh.hpp - BVH reader (validating, for user reference motions), conversion to the feature skeleton
// (the C++ twin of tools/bpc_ref/bvh.py read_bvh and features.py load_bvh_motion), and the BVH writer.
//
// Reader: HIERARCHY (ROOT / JOINT / End Site / OFFSET / CHANNELS) + MOTION (Frames, Frame Time, one line of
// numbers per frame). Rotation channels are Euler degrees composed in listed order (R = R_1 R_2 R_3, column
// vectors); position channels replace the OFFSET component. Every error is a bpc::Error "file:line: what: 'text'"
// (or "file: what" when no line applies): unexpected tokens, unbalanced braces, bad CHANNELS, a wrong number of
// values on a frame line, non-numeric tokens, NaN / inf, zero frames, a frame count that disagrees with the
// lines, a frame time outside [0.001, 1] s (1 to 1000 fps), an absurd value (|v| > kMaxBvhValue), more than
// kMaxBvhFrames frames. Memory is bounded by what the file holds: nothing is reserved from the header's frame
// count, and the resampled motion may not exceed kMaxBvhFrames frames either (a 1 fps file grows 20x).
//
// Conversion (bvh_to_motion): the Bandai hierarchy joint_Root > Hips > ... with the 21 joint names of
// skeleton.json (matched by name; child order may differ). joint_Root (if present) is folded into Hips; local
// rotations go to the world-aligned frames of skeleton.json, R'_j = A_parent R_j A_j^T (Hips: G_Hips A_Hips^T);
// offsets o'_j = A_parent median_t(t_j) / 100 (centimetres -> metres); resampled to the skeleton fps (root
// position linear, rotations slerp); positions by FK. Unknown joints, missing joints, wrong parents and fewer
// than 2 frames are errors naming the file (and the JOINT line).
//
// Writer (motion_to_bvh): the Bandai hierarchy in the Bandai (bone-aligned) joint frames, so the files look like
// the source data and read back through the same conversion: joint_Root static at the origin (6 channels, all
// zero), Hips with 6 channels (Xposition Yposition Zposition Zrotation Xrotation Yrotation), every other joint
// 3 rotation channels (Zrotation Xrotation Yrotation) - or 6 channels like the source files with
// BvhWriteOptions::all_position_channels. ZXY Euler degrees, centimetres (BvhWriteOptions::metres: metres, for
// tools that take BVH in metres; the reader above expects centimetres), Frame Time = 1 / fps. Every leaf
// joint (Head, Hands, Toes) ends in an End Site half its own bone's length (at least 5 cm) further along that
// bone, so that importers make no zero-length bones; readers ignore End Site offsets.
#pragma once

#include <glm/glm.hpp>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>
#include <string>
#include <unordered_set>
#include <vector>

#include "bpc/core/error.hpp"
#include "bpc/core/io.hpp"
#include "bpc/skeleton/features.hpp"
#include "bpc/skeleton/rotation.hpp"
#include "bpc/skeleton/skeleton.hpp"

namespace bpc {
namespace skel {

/// Most frames a BVH file may declare, and most frames its motion may have after resampling to the skeleton's
/// fps (100,000 frames: 83 minutes at 20 fps).
constexpr int kMaxBvhFrames = 100000;
/// Largest magnitude of an OFFSET or motion value (centimetres or degrees); anything larger is not a motion.
constexpr double kMaxBvhValue = 1e6;
/// Most values per frame line (joints x channels).
constexpr int kMaxBvhChannels = 1 << 16;

/// One joint of a BVH hierarchy.
struct BvhJoint {
  std::string name;                   ///< joint name
  int parent = -1;                    ///< index of the parent joint in Bvh::joints, -1 for the root
  glm::dvec3 offset{0.0};             ///< OFFSET (file units)
  std::vector<std::string> channels;  ///< e.g. {"Xposition", ..., "Yrotation"}
  int channel_start = 0;              ///< first column of this joint in a frame line
  int line = 0;                       ///< 1-based line of its ROOT / JOINT keyword
};

/// A parsed BVH file (raw channel values, file units).
struct Bvh {
  std::string path;               ///< file name used in messages
  std::vector<BvhJoint> joints;   ///< in file (depth-first) order
  double frame_time = 0;          ///< seconds per frame
  int n_frames = 0;               ///< frame count
  int n_channels = 0;             ///< values per frame line
  std::vector<double> motion;     ///< [n_frames * n_channels]
  std::vector<int> frame_lines;   ///< 1-based line of each frame

  /// Frames per second (1 / frame_time).
  double fps() const { return 1.0 / frame_time; }
  /// Index of a joint by name, -1 when absent.
  int find(const std::string& name) const {
    for (size_t j = 0; j < joints.size(); ++j)
      if (joints[j].name == name) return static_cast<int>(j);
    return -1;
  }
  /// Local translation (position channels, else OFFSET; file units) and rotation of joint j at frame t.
  void local_transform(int t, int j, glm::dvec3& trans, glm::dmat3& rot) const {
    const BvhJoint& jt = joints[j];
    const double* v = motion.data() + static_cast<size_t>(t) * n_channels + jt.channel_start;
    trans = jt.offset;
    rot = glm::dmat3(1.0);
    for (size_t k = 0; k < jt.channels.size(); ++k) {
      const char axis = static_cast<char>(std::toupper(static_cast<unsigned char>(jt.channels[k][0])));
      const int a = axis - 'X';
      if (jt.channels[k].size() > 8 && jt.channels[k].compare(1, std::string::npos, "position") == 0)
        trans[a] = v[k];
      else
        rot = rot * axis_rotation(axis, v[k] * (3.141592653589793 / 180.0));
    }
  }
};

namespace detail {
inline std::vector<std::string> split_ws(const std::string& s) {
  std::vector<std::string> out;
  std::istringstream is(s);
  std::string t;
  while (is >> t) out.push_back(t);
  return out;
}
inline std::string trim(const std::string& s) {
  size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return s.substr(b, e - b);
}
// Locale-independent number parse of a whole token (optional leading '+', as Python's float()).
inline bool parse_double(const std::string& tok, double& v) {
  const char* b = tok.data();
  const char* e = b + tok.size();
  if (b != e && *b == '+') {
    ++b;
    if (b != e && (*b == '-' || *b == '+')) return false;
  }
  if (b == e) return false;
  auto r = std::from_chars(b, e, v);
  return r.ec == std::errc() && r.ptr == e;
}
inline bool valid_channel(const std::string& c) {
  if (c.size() != 9) return false;
  const char a = static_cast<char>(std::toupper(static_cast<unsigned char>(c[0])));
  if (a != 'X' && a != 'Y' && a != 'Z') return false;
  const std::string rest = c.substr(1);
  return rest == "position" || rest == "rotation";
}
}  // namespace detail

/// Parses BVH text; `path` names it in messages. Throws bpc::Error as described in the file comment.
inline Bvh parse_bvh(const std::string& text, const std::string& path) {
  std::vector<std::string> lines;
  {
    std::string cur;
    std::istringstream is(text);
    while (std::getline(is, cur)) {
      if (!cur.empty() && cur.back() == '\r') cur.pop_back();
      lines.push_back(cur);
    }
  }
  const int n = static_cast<int>(lines.size());
  auto err = [&](const std::string& msg, int ln) {
    if (ln >= 0 && ln < n) fail(path, ":", ln + 1, ": ", msg, ": '", detail::trim(lines[ln]), "'");
    fail(path, ": ", msg);
  };
  Bvh b;
  b.path = path;
  int i = 0;
  while (i < n && detail::trim(lines[i]).empty()) ++i;
  if (i >= n || detail::trim(lines[i]) != "HIERARCHY") err("expected HIERARCHY", i < n ? i : -1);
  ++i;
  std::vector<int> stack;  // joint index, or -2 for an End Site block
  std::unordered_set<std::string> names;  // joint names so far (duplicate check in O(1))
  int pending = -1;
  bool pending_end = false, root_closed = false, saw_motion = false;
  for (; i < n; ++i) {
    const std::vector<std::string> tok = detail::split_ws(lines[i]);
    if (tok.empty()) continue;
    const std::string& key = tok[0];
    if (key == "ROOT" || key == "JOINT") {
      if (tok.size() != 2) err("expected one joint name", i);
      if (key == "ROOT" && !b.joints.empty()) err("only one ROOT is supported", i);
      if (key == "JOINT" && (b.joints.empty() || stack.empty() || root_closed)) err("JOINT outside the ROOT", i);
      if (pending >= 0 || pending_end) err("expected '{'", i);
      if (!stack.empty() && stack.back() == -2) err("JOINT inside an End Site", i);
      if (!names.insert(tok[1]).second) err("duplicate joint name", i);
      BvhJoint j;
      j.name = tok[1];
      j.parent = stack.empty() ? -1 : stack.back();
      j.line = i + 1;
      b.joints.push_back(j);
      pending = static_cast<int>(b.joints.size()) - 1;
    } else if (key == "End") {
      if (stack.empty() || stack.back() < 0 || pending >= 0 || pending_end) err("End Site outside a joint", i);
      pending_end = true;
    } else if (key == "{") {
      if (tok.size() != 1) err("unexpected text after '{'", i);
      if (pending_end) {
        stack.push_back(-2);
        pending_end = false;
      } else if (pending >= 0) {
        stack.push_back(pending);
        pending = -1;
      } else {
        err("unexpected '{'", i);
      }
    } else if (key == "}") {
      if (stack.empty()) err("unbalanced '}'", i);
      stack.pop_back();
      if (stack.empty()) root_closed = true;
    } else if (key == "OFFSET") {
      if (tok.size() != 4) err("OFFSET needs 3 numbers", i);
      if (stack.empty() || pending >= 0 || pending_end) err("OFFSET outside a joint", i);
      glm::dvec3 o;
      for (int a = 0; a < 3; ++a) {
        if (!detail::parse_double(tok[1 + a], o[a])) err("bad number '" + tok[1 + a] + "' in OFFSET", i);
        if (!std::isfinite(o[a])) err("non-finite OFFSET", i);
        if (std::abs(o[a]) > kMaxBvhValue) err("absurd OFFSET value '" + tok[1 + a] + "' (|v| > 1e6)", i);
      }
      if (stack.back() >= 0) b.joints[stack.back()].offset = o;
    } else if (key == "CHANNELS") {
      if (stack.empty() || stack.back() < 0 || pending >= 0) err("CHANNELS outside a joint", i);
      if (tok.size() < 2) err("bad CHANNELS count", i);
      double k = 0;
      if (!detail::parse_double(tok[1], k) || k < 0 || k != std::floor(k) || k > 64) err("bad CHANNELS count", i);
      if (static_cast<size_t>(k) + 2 != tok.size())
        err("CHANNELS declares " + tok[1] + " channels but lists " + std::to_string(tok.size() - 2), i);
      BvhJoint& j = b.joints[stack.back()];
      if (!j.channels.empty()) err("second CHANNELS line for joint " + j.name, i);
      for (size_t c = 2; c < tok.size(); ++c) {
        if (!detail::valid_channel(tok[c])) err("unknown channel '" + tok[c] + "'", i);
        j.channels.push_back(tok[c]);
      }
    } else if (key == "MOTION") {
      if (!stack.empty() || pending >= 0 || pending_end) err("MOTION before the hierarchy is closed", i);
      saw_motion = true;
      ++i;
      break;
    } else {
      err("unexpected token", i);
    }
  }
  if (!saw_motion) err("no MOTION section", -1);
  if (b.joints.empty()) err("no joints", -1);
  for (auto& j : b.joints) {
    j.channel_start = b.n_channels;
    b.n_channels += static_cast<int>(j.channels.size());
    if (b.n_channels > kMaxBvhChannels) err("more than " + std::to_string(kMaxBvhChannels) + " channels", j.line - 1);
  }
  auto header = [&](const std::string& prefix) -> std::string {
    while (i < n && detail::trim(lines[i]).empty()) ++i;
    if (i >= n) err("expected '" + prefix + "'", -1);
    const std::string t = detail::trim(lines[i]);
    if (t.compare(0, prefix.size(), prefix) != 0) err("expected '" + prefix + "'", i);
    return detail::trim(t.substr(prefix.size()));
  };
  {
    const std::string v = header("Frames:");
    double f = -1;
    if (!detail::parse_double(v, f) || f != std::floor(f) || f < 0) err("bad frame count", i);
    if (f == 0) err("the file has zero frames", i);
    if (f > kMaxBvhFrames) err("more than " + std::to_string(kMaxBvhFrames) + " frames", i);
    b.n_frames = static_cast<int>(f);
    ++i;
  }
  {
    const std::string v = header("Frame Time:");
    double ft = 0;
    if (!detail::parse_double(v, ft)) err("bad frame time", i);
    if (!(ft >= 1e-3 && ft <= 1.0)) err("absurd frame time (expected 0.001 to 1 s per frame)", i);
    b.frame_time = ft;
    ++i;
  }
  // Reserve only what the remaining lines can hold: the header's count is a claim, not a size to allocate.
  b.motion.reserve(static_cast<size_t>(std::min(b.n_frames, n - i)) * static_cast<size_t>(b.n_channels));
  for (; i < n; ++i) {
    const std::vector<std::string> tok = detail::split_ws(lines[i]);
    if (tok.empty()) continue;
    if (static_cast<int>(b.frame_lines.size()) == b.n_frames)
      err("more motion lines than the " + std::to_string(b.n_frames) + " frames of the header", i);
    if (static_cast<int>(tok.size()) != b.n_channels)
      err("expected " + std::to_string(b.n_channels) + " values, got " + std::to_string(tok.size()), i);
    for (const auto& t : tok) {
      double v;
      if (!detail::parse_double(t, v)) err("bad number '" + t + "' in motion data", i);
      if (!std::isfinite(v)) err("non-finite value '" + t + "' in motion data", i);
      if (std::abs(v) > kMaxBvhValue) err("absurd value '" + t + "' in motion data (|v| > 1e6)", i);
      b.motion.push_back(v);
    }
    b.frame_lines.push_back(i + 1);
  }
  if (static_cast<int>(b.frame_lines.size()) < b.n_frames)
    err("header says " + std::to_string(b.n_frames) + " frames but only " + std::to_string(b.frame_lines.size()) +
            " motion lines",
        -1);
  return b;
}

/// Reads a BVH file (parse_bvh): a regular file of at most kMaxBvhFileBytes. Throws bpc::Error
/// "BVH file: cannot open file 'path': not found" when it cannot be opened.
inline Bvh read_bvh(const std::string& path) {
  return parse_bvh(read_regular_file(path, kMaxBvhFileBytes, "BVH file"), path);
}

/// The BVH's motion on the feature skeleton at the skeleton's fps (features.load_bvh_motion; see the file
/// comment). Throws bpc::Error for unknown / missing / re-parented joints and fewer than 2 frames.
inline Motion bvh_to_motion(const Bvh& b, const Skeleton& s) {
  const int J = s.n_joints(), BJ = static_cast<int>(b.joints.size());
  const bool drop = b.joints[0].name == s.bvh_source_root;
  std::vector<int> bvh_of(J, -1);  // skeleton joint -> bvh joint
  for (int k = drop ? 1 : 0; k < BJ; ++k) {
    const BvhJoint& jt = b.joints[k];
    const int j = s.find_joint(jt.name);
    if (j < 0) {
      std::string known;
      for (const auto& nm : s.names) known += (known.empty() ? "" : ", ") + nm;
      fail(b.path, ":", jt.line, ": unknown joint '", jt.name, "' (the Bandai skeleton has ", s.bvh_source_root, ", ",
           known, ")");
    }
    bvh_of[j] = k;
  }
  std::string missing;
  for (int j = 0; j < J; ++j)
    if (bvh_of[j] < 0) missing += (missing.empty() ? "" : ", ") + s.names[j];
  BPC_CHECK(missing.empty(), b.path, ": missing joints of the Bandai skeleton: ", missing);
  for (int j = 0; j < J; ++j) {
    const BvhJoint& jt = b.joints[bvh_of[j]];
    const int want = s.parents[j] < 0 ? (drop ? 0 : -1) : bvh_of[s.parents[j]];
    if (jt.parent != want) {
      const std::string have = jt.parent < 0 ? "(none)" : b.joints[jt.parent].name;
      const std::string exp = s.parents[j] < 0 ? (drop ? s.bvh_source_root : "(none)") : s.names[s.parents[j]];
      fail(b.path, ":", jt.line, ": joint '", jt.name, "' has parent '", have, "', the skeleton expects '", exp, "'");
    }
  }
  BPC_CHECK(b.n_frames >= 2, b.path, ": only ", b.n_frames, " frames (need at least 2)");
  const int T = b.n_frames;
  std::vector<glm::dvec3> trans(static_cast<size_t>(T) * J);
  std::vector<glm::dmat3> rots(static_cast<size_t>(T) * J);
  for (int t = 0; t < T; ++t) {
    for (int j = 0; j < J; ++j) {
      glm::dvec3 tr;
      glm::dmat3 r;
      b.local_transform(t, bvh_of[j], tr, r);
      trans[static_cast<size_t>(t) * J + j] = tr / 100.0;
      rots[static_cast<size_t>(t) * J + j] = r;
    }
    if (drop) {  // fold joint_Root into Hips
      glm::dvec3 t0;
      glm::dmat3 g0;
      b.local_transform(t, 0, t0, g0);
      t0 /= 100.0;
      const size_t h = static_cast<size_t>(t) * J;
      trans[h] = t0 + g0 * trans[h];
      rots[h] = g0 * rots[h];
    }
  }
  // world-aligned local rotations as quaternions
  const auto& A = s.bind;
  std::vector<glm::dquat> q(static_cast<size_t>(T) * J);
  for (int t = 0; t < T; ++t)
    for (int j = 0; j < J; ++j) {
      const size_t i = static_cast<size_t>(t) * J + j;
      const glm::dmat3 r = j == 0 ? rots[i] * glm::transpose(A[0]) : A[s.parents[j]] * rots[i] * glm::transpose(A[j]);
      q[i] = mat_to_quat(r);
    }
  // offsets: median over frames of each joint's translation, per component
  std::vector<glm::dvec3> offs(J, glm::dvec3(0.0));
  std::vector<double> col(T);
  for (int j = 1; j < J; ++j) {
    glm::dvec3 med;
    for (int a = 0; a < 3; ++a) {
      for (int t = 0; t < T; ++t) col[t] = trans[static_cast<size_t>(t) * J + j][a];
      std::sort(col.begin(), col.end());
      med[a] = T % 2 ? col[T / 2] : (col[T / 2 - 1] + col[T / 2]) / 2;
    }
    offs[j] = A[s.parents[j]] * med;
  }
  // resample to the skeleton fps (features.resample)
  const double src = b.fps(), dst = s.fps;
  const double dur = (T - 1) / src;
  const double n_resampled = std::floor(dur * dst + 1e-6) + 1;
  BPC_CHECK(n_resampled <= kMaxBvhFrames, b.path, ": ", T, " frames at ", src, " fps resample to ", n_resampled,
            " frames at ", dst, " fps, more than the limit of ", kMaxBvhFrames);
  const int n = static_cast<int>(n_resampled);
  Motion m(n, J, dst);
  m.offsets = offs;
  std::vector<glm::dvec3> root(n);
  for (int k = 0; k < n; ++k) {
    const double sk = k * (src / dst);
    const int i0 = std::clamp(static_cast<int>(std::floor(sk + 1e-9)), 0, T - 1);
    const int i1 = std::clamp(i0 + 1, 0, T - 1);
    const double w = sk - i0;
    root[k] = trans[static_cast<size_t>(i0) * J] * (1 - w) + trans[static_cast<size_t>(i1) * J] * w;
    for (int j = 0; j < J; ++j)
      m.rot(k, j) = quat_to_mat(slerp(q[static_cast<size_t>(i0) * J + j], q[static_cast<size_t>(i1) * J + j], w));
  }
  m.positions = fk(s.parents, root, m.rotations, m.offsets);
  return m;
}

/// read_bvh + bvh_to_motion.
inline Motion read_bvh_motion(const std::string& path, const Skeleton& s) { return bvh_to_motion(read_bvh(path), s); }

/// A BVH file -> features [T-1, D] exactly as the Python data pipeline makes them (canonicalised), ready to be
/// normalised and fed to the phase extractor or the VAE encoder.
inline Mat bvh_to_features(const std::string& path, const Skeleton& s) {
  return motion_to_features(read_bvh_motion(path, s), s, true);
}

/// The motion with one frame appended: the last pose moved on by the last frame's horizontal root velocity
/// (rotations and root height held). Features of T + 1 frames have T rows, so this makes a T-frame motion give
/// T feature rows whose first T - 1 rows equal motion_to_features of the motion itself (the appended pose
/// changes neither the floor, the start nor the heading of the canonicalisation).
inline Motion extended_by_one_frame(const Motion& m) {
  BPC_CHECK(m.n_frames >= 2, "extended_by_one_frame: the motion has ", m.n_frames, " frame(s), need at least 2");
  Motion e = m;
  const int T = m.n_frames, J = m.n_joints;
  glm::dvec3 v = m.pos(T - 1, 0) - m.pos(T - 2, 0);
  v.y = 0.0;
  e.n_frames = T + 1;
  for (int j = 0; j < J; ++j) e.positions.push_back(m.pos(T - 1, j) + v);
  for (int j = 0; j < J; ++j) e.rotations.push_back(m.rot(T - 1, j));
  return e;
}

/// A user's reference BVH of T frames -> features [T, D] (bvh_to_features of the motion extended by one frame),
/// so that extract -> edit -> generate rounds keep their length: a motion generated at T frames, written as
/// BVH and read back as control gives T rows again.
inline Mat bvh_to_control_features(const std::string& path, const Skeleton& s) {
  return motion_to_features(extended_by_one_frame(read_bvh_motion(path, s)), s, true);
}

/// Options of the BVH writer.
struct BvhWriteOptions {
  bool all_position_channels = false;  ///< 6 channels on every joint (as the Bandai source files) instead of 3
  int decimals = 6;                    ///< digits after the decimal point of every value
  bool metres = false;                 ///< offsets and root positions in metres instead of centimetres
};

namespace detail {
inline void put_num(std::string& out, double v, int decimals) {
  char buf[64];
  if (v == 0) v = 0;  // no "-0"
  auto r = std::to_chars(buf, buf + sizeof(buf), v, std::chars_format::fixed, decimals);
  out.append(buf, r.ptr);
}
}  // namespace detail

/// A motion on the feature skeleton as BVH text (format in the file comment). Throws bpc::Error when the
/// motion does not fit the skeleton.
inline std::string motion_to_bvh(const Motion& m, const Skeleton& s, const BvhWriteOptions& opt = {}) {
  m.validate();
  const int J = s.n_joints(), T = m.n_frames;
  BPC_CHECK(m.n_joints == J, "motion_to_bvh: the motion has ", m.n_joints, " joints, the skeleton ", J);
  BPC_CHECK(opt.decimals >= 0 && opt.decimals <= 12, "motion_to_bvh: decimals must be in [0, 12]");
  const auto& A = s.bind;
  std::vector<std::vector<int>> children(J);
  for (int j = 1; j < J; ++j) children[s.parents[j]].push_back(j);
  std::string out = "HIERARCHY\nROOT " + s.bvh_source_root + "\n{\n  OFFSET 0 0 0\n"
                    "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n";
  std::vector<int> order;
  const char* six = "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation";
  const char* three = "CHANNELS 3 Zrotation Xrotation Yrotation";
  const double unit = opt.metres ? 1.0 : 100.0;
  auto offset_of = [&](int j) -> glm::dvec3 {
    return j == 0 ? s.offsets[0] * unit : glm::transpose(A[s.parents[j]]) * m.offsets[j] * unit;
  };
  // End Site of a leaf joint j, in its own (Bandai) frame: along its bone, half its length, >= 5 cm.
  auto end_site_of = [&](int j) -> glm::dvec3 {
    const glm::dvec3 o = m.offsets[j];
    const double len = std::sqrt(glm::dot(o, o));
    const glm::dvec3 dir = len > 1e-9 ? o / len : glm::dvec3(0, 1, 0);
    return glm::transpose(A[j]) * dir * std::max(0.5 * len, 0.05) * unit;
  };
  auto emit = [&](auto&& self, int j, int depth) -> void {
    order.push_back(j);
    const std::string ind(2 * depth, ' ');
    out += ind + "JOINT " + s.names[j] + "\n" + ind + "{\n" + ind + "  OFFSET ";
    const glm::dvec3 o = offset_of(j);
    for (int a = 0; a < 3; ++a) {
      if (a) out += ' ';
      detail::put_num(out, o[a], opt.decimals);
    }
    out += "\n" + ind + "  " + ((j == 0 || opt.all_position_channels) ? six : three) + "\n";
    for (int c : children[j]) self(self, c, depth + 1);
    if (children[j].empty()) {
      out += ind + "  End Site\n" + ind + "  {\n" + ind + "    OFFSET ";
      const glm::dvec3 e = end_site_of(j);
      for (int a = 0; a < 3; ++a) {
        if (a) out += ' ';
        detail::put_num(out, e[a], opt.decimals);
      }
      out += "\n" + ind + "  }\n";
    }
    out += ind + "}\n";
  };
  emit(emit, 0, 1);
  out += "}\nMOTION\nFrames: " + std::to_string(T) + "\nFrame Time: ";
  {
    char buf[64];
    auto r = std::to_chars(buf, buf + sizeof(buf), 1.0 / m.fps);
    out.append(buf, r.ptr);
  }
  out += "\n";
  for (int t = 0; t < T; ++t) {
    for (int k = 0; k < 6; ++k) out += k ? " 0" : "0";  // joint_Root
    for (int j : order) {
      const glm::dmat3 rb = j == 0 ? m.rot(t, 0) * A[0] : glm::transpose(A[s.parents[j]]) * m.rot(t, j) * A[j];
      if (j == 0 || opt.all_position_channels) {
        const glm::dvec3 p = j == 0 ? m.pos(t, 0) * unit : offset_of(j);
        for (int a = 0; a < 3; ++a) {
          out += ' ';
          detail::put_num(out, p[a], opt.decimals);
        }
      }
      for (double v : matrix_to_euler_zxy(rb)) {
        out += ' ';
        detail::put_num(out, v, opt.decimals);
      }
    }
    out += '\n';
  }
  return out;
}

/// Writes motion_to_bvh(m, s, opt) to `path` atomically (write_file_atomic); throws bpc::Error when the file
/// cannot be written.
inline void write_bvh(const std::string& path, const Motion& m, const Skeleton& s, const BvhWriteOptions& opt = {}) {
  write_file_atomic(path, motion_to_bvh(m, s, opt), "BVH output");
}

}  // namespace skel
}  // namespace bpc
