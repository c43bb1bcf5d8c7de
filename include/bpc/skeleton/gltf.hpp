// bpc/skeleton/gltf.hpp - a motion on the feature skeleton as glTF 2.0 (nlohmann-json), for game engines and
// DCC tools (Godot, Unity, Unreal, Blender import glTF natively).
//
// The file holds one scene with
//   - one node per joint (names of skeleton.json, the hierarchy of its parents), rest translation = the
//     joint's offset, rest rotation = identity: the rest pose is the skeleton's T-pose in world-aligned frames
//     (metres, +Y up, the character faces +Z: glTF's own conventions, no conversion);
//   - a skin over those joints (joint order = skeleton.json order) with inverse bind matrices of that rest
//     pose, and a small skinned stick-figure mesh (one thin pyramid per bone, rigidly bound to the parent
//     joint) so that viewers show something and importers keep the skin;
//   - one animation "motion" (LINEAR, T keyframes at 1 / fps): the translation of the root joint (its global
//     position, metres) and the rotation of every joint (the local parent-relative rotations, joint 0
//     global; quaternions x y z w, sign-continuous between frames).
// Binary data lives in one buffer: embedded as a base64 data: URI (.gltf) or as the BIN chunk (.glb).
// Joint positions by the glTF node transforms are the FK of the rotations with the offsets (skel::fk), as
// for the BVH writer.
#pragma once

#include <glm/glm.hpp>
#include <glm/gtc/quaternion.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "bpc/core/error.hpp"
#include "bpc/skeleton/features.hpp"
#include "bpc/skeleton/rotation.hpp"
#include "bpc/skeleton/skeleton.hpp"

namespace bpc {
namespace skel {

/// Options of the glTF writer.
struct GltfWriteOptions {
  bool binary = false;         ///< GLB (binary container) instead of .gltf JSON with an embedded buffer
  bool mesh = true;            ///< include the skinned stick-figure mesh
  double bone_radius = 0.015;  ///< half width of the mesh's bone pyramids at their base (metres)
  std::string generator = "bpc";  ///< asset.generator
};

namespace detail {

/// Little-endian binary buffer with 4-byte aligned blocks (glTF accessor alignment).
class GltfBuffer {
 public:
  /// Appends `n` values of `bytes_each` bytes; returns the byte offset of the block (4-aligned).
  size_t append(const void* data, size_t bytes) {
    while (bytes_.size() % 4) bytes_.push_back(0);
    const size_t at = bytes_.size();
    const auto* p = static_cast<const unsigned char*>(data);
    bytes_.insert(bytes_.end(), p, p + bytes);
    return at;
  }
  const std::vector<unsigned char>& bytes() const { return bytes_; }
  /// Pads the buffer to a multiple of 4 bytes (GLB chunks).
  void pad() {
    while (bytes_.size() % 4) bytes_.push_back(0);
  }

 private:
  std::vector<unsigned char> bytes_;
};

inline std::string base64(const std::vector<unsigned char>& in) {
  static const char* t = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((in.size() + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const unsigned v = (unsigned(in[i]) << 16) | (unsigned(in[i + 1]) << 8) | unsigned(in[i + 2]);
    out += t[(v >> 18) & 63], out += t[(v >> 12) & 63], out += t[(v >> 6) & 63], out += t[v & 63];
  }
  if (i + 1 == in.size()) {
    const unsigned v = unsigned(in[i]) << 16;
    out += t[(v >> 18) & 63], out += t[(v >> 12) & 63], out += "==";
  } else if (i + 2 == in.size()) {
    const unsigned v = (unsigned(in[i]) << 16) | (unsigned(in[i + 1]) << 8);
    out += t[(v >> 18) & 63], out += t[(v >> 12) & 63], out += t[(v >> 6) & 63], out += '=';
  }
  return out;
}

inline void put_u32(std::string& out, std::uint32_t v) {
  for (int k = 0; k < 4; ++k) out += static_cast<char>((v >> (8 * k)) & 0xff);
}

}  // namespace detail

/// What a file name asks for: glTF JSON (".gltf"), binary glTF (".glb", both case-insensitive) or neither.
enum class GltfFile { None, Gltf, Glb };
inline GltfFile gltf_file_kind(const std::string& path) {
  const size_t dot = path.find_last_of('.');
  const size_t slash = path.find_last_of("/\\");
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return GltfFile::None;
  std::string ext = path.substr(dot);
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext == ".gltf" ? GltfFile::Gltf : ext == ".glb" ? GltfFile::Glb : GltfFile::None;
}

/// The rest-pose global position of every joint: offsets accumulated from the root, the root at the
/// skeleton's rest root offset (skeleton.json offsets[0], metres).
inline std::vector<glm::dvec3> rest_positions(const Skeleton& s, const std::vector<glm::dvec3>& offsets) {
  std::vector<glm::dvec3> p(s.n_joints());
  for (int j = 0; j < s.n_joints(); ++j) p[j] = s.parents[j] < 0 ? s.offsets[j] : p[s.parents[j]] + offsets[j];
  return p;
}

/// The motion as glTF 2.0 (layout in the file comment): the .gltf JSON text, or the .glb bytes when
/// opt.binary. Throws bpc::Error when the motion does not fit the skeleton.
inline std::string motion_to_gltf(const Motion& m, const Skeleton& s, const GltfWriteOptions& opt = {}) {
  m.validate();
  const int J = s.n_joints(), T = m.n_frames;
  BPC_CHECK(m.n_joints == J, "motion_to_gltf: the motion has ", m.n_joints, " joints, the skeleton ", J);
  BPC_CHECK(opt.bone_radius > 0 && std::isfinite(opt.bone_radius), "motion_to_gltf: bone_radius must be positive");
  using nlohmann::json;
  detail::GltfBuffer buf;
  json views = json::array(), accessors = json::array();
  // One buffer view + accessor per block; returns the accessor index.
  auto add = [&](const void* data, size_t bytes, int count, const char* type, int component, int target,
                 const json& min, const json& max) {
    const size_t at = buf.append(data, bytes);
    json v = {{"buffer", 0}, {"byteOffset", at}, {"byteLength", bytes}};
    if (target) v["target"] = target;
    views.push_back(v);
    json a = {{"bufferView", views.size() - 1}, {"componentType", component}, {"count", count}, {"type", type}};
    if (!min.is_null()) a["min"] = min, a["max"] = max;
    accessors.push_back(a);
    return static_cast<int>(accessors.size() - 1);
  };
  constexpr int kFloat = 5126, kUShort = 5123, kArrayBuffer = 34962, kElementArrayBuffer = 34963;

  // Nodes: joints 0..J-1 = node 0..J-1, the mesh node J.
  const std::vector<glm::dvec3> rest = rest_positions(s, m.offsets);
  std::vector<std::vector<int>> children(J);
  for (int j = 1; j < J; ++j) children[s.parents[j]].push_back(j);
  json nodes = json::array();
  for (int j = 0; j < J; ++j) {
    const glm::dvec3 t = s.parents[j] < 0 ? s.offsets[j] : m.offsets[j];
    json n = {{"name", s.names[j]}, {"translation", {t.x, t.y, t.z}}};
    if (!children[j].empty()) n["children"] = children[j];
    nodes.push_back(n);
  }

  // Skin: inverse bind matrices of the rest pose (identity rotation, translation -rest), column-major.
  std::vector<float> ibm(static_cast<size_t>(J) * 16, 0.0f);
  for (int j = 0; j < J; ++j) {
    float* mtx = ibm.data() + 16 * j;
    mtx[0] = mtx[5] = mtx[10] = mtx[15] = 1.0f;
    for (int a = 0; a < 3; ++a) mtx[12 + a] = static_cast<float>(-rest[j][a]);
  }
  std::vector<int> joint_nodes(J);
  for (int j = 0; j < J; ++j) joint_nodes[j] = j;
  const int ibm_acc = add(ibm.data(), ibm.size() * sizeof(float), J, "MAT4", kFloat, 0, json(), json());
  json skin = {{"name", "bpc_skeleton"}, {"joints", joint_nodes}, {"inverseBindMatrices", ibm_acc}, {"skeleton", 0}};

  json meshes = json::array();
  if (opt.mesh) {
    // One pyramid per bone: a square base around the parent joint, the apex at the child joint; bound to
    // the parent with weight 1.
    std::vector<float> pos;
    std::vector<std::uint16_t> jnt, idx;
    std::vector<float> wgt;
    for (int j = 1; j < J; ++j) {
      const int p = s.parents[j];
      const glm::dvec3 a = rest[p], b = rest[j];
      const glm::dvec3 d = b - a;
      const double len = std::sqrt(glm::dot(d, d));
      if (len < 1e-6) continue;
      const glm::dvec3 u = d / len;
      const glm::dvec3 ref = std::abs(u.y) < 0.9 ? glm::dvec3(0, 1, 0) : glm::dvec3(1, 0, 0);
      const glm::dvec3 e1 = glm::normalize(glm::cross(u, ref)), e2 = glm::cross(u, e1);
      const double r = std::min(opt.bone_radius, 0.25 * len);
      const glm::dvec3 base = a + 0.1 * d;
      const glm::dvec3 v[5] = {base + r * e1, base + r * e2, base - r * e1, base - r * e2, b};
      const auto first = static_cast<std::uint16_t>(pos.size() / 3);
      for (const auto& q : v) {
        for (int c = 0; c < 3; ++c) pos.push_back(static_cast<float>(q[c]));
        jnt.insert(jnt.end(), {static_cast<std::uint16_t>(p), 0, 0, 0});
        wgt.insert(wgt.end(), {1.0f, 0.0f, 0.0f, 0.0f});
      }
      const int tri[6][3] = {{0, 1, 4}, {1, 2, 4}, {2, 3, 4}, {3, 0, 4}, {0, 2, 1}, {0, 3, 2}};
      for (const auto& f : tri)
        for (int k : f) idx.push_back(static_cast<std::uint16_t>(first + k));
    }
    BPC_CHECK(pos.size() / 3 < 65535, "motion_to_gltf: too many joints for the mesh");
    json mn = json::array(), mx = json::array();
    for (int c = 0; c < 3; ++c) {
      float lo = std::numeric_limits<float>::max(), hi = -lo;
      for (size_t i = c; i < pos.size(); i += 3) lo = std::min(lo, pos[i]), hi = std::max(hi, pos[i]);
      mn.push_back(lo), mx.push_back(hi);
    }
    const int nv = static_cast<int>(pos.size() / 3);
    const int a_pos = add(pos.data(), pos.size() * sizeof(float), nv, "VEC3", kFloat, kArrayBuffer, mn, mx);
    const int a_jnt = add(jnt.data(), jnt.size() * sizeof(std::uint16_t), nv, "VEC4", kUShort, kArrayBuffer, json(), json());
    const int a_wgt = add(wgt.data(), wgt.size() * sizeof(float), nv, "VEC4", kFloat, kArrayBuffer, json(), json());
    const int a_idx = add(idx.data(), idx.size() * sizeof(std::uint16_t), static_cast<int>(idx.size()), "SCALAR", kUShort,
                          kElementArrayBuffer, json(), json());
    meshes.push_back({{"name", "bpc_bones"},
                      {"primitives", {{{"attributes", {{"POSITION", a_pos}, {"JOINTS_0", a_jnt}, {"WEIGHTS_0", a_wgt}}},
                                       {"indices", a_idx}, {"mode", 4}}}}});
    nodes.push_back({{"name", "bpc_bones"}, {"mesh", 0}, {"skin", 0}});
  }

  // Animation: times, root translation, every joint's rotation.
  std::vector<float> times(T);
  for (int t = 0; t < T; ++t) times[t] = static_cast<float>(t / m.fps);
  const int a_time = add(times.data(), times.size() * sizeof(float), T, "SCALAR", kFloat, 0, json::array({times.front()}),
                         json::array({times.back()}));
  json samplers = json::array(), channels = json::array();
  auto channel = [&](int output, int node, const char* path) {
    samplers.push_back({{"input", a_time}, {"output", output}, {"interpolation", "LINEAR"}});
    channels.push_back({{"sampler", samplers.size() - 1}, {"target", {{"node", node}, {"path", path}}}});
  };
  {
    std::vector<float> tr(static_cast<size_t>(T) * 3);
    for (int t = 0; t < T; ++t)
      for (int c = 0; c < 3; ++c) tr[static_cast<size_t>(t) * 3 + c] = static_cast<float>(m.pos(t, 0)[c]);
    channel(add(tr.data(), tr.size() * sizeof(float), T, "VEC3", kFloat, 0, json(), json()), 0, "translation");
  }
  for (int j = 0; j < J; ++j) {
    std::vector<float> q(static_cast<size_t>(T) * 4);
    glm::dquat prev(1, 0, 0, 0);
    for (int t = 0; t < T; ++t) {
      glm::dquat r = glm::normalize(mat_to_quat(m.rot(t, j)));
      if (t > 0 && glm::dot(r, prev) < 0) r = -r;  // shortest path for LINEAR (slerp) interpolation
      prev = r;
      float* o = q.data() + static_cast<size_t>(t) * 4;
      o[0] = static_cast<float>(r.x), o[1] = static_cast<float>(r.y), o[2] = static_cast<float>(r.z);
      o[3] = static_cast<float>(r.w);
    }
    channel(add(q.data(), q.size() * sizeof(float), T, "VEC4", kFloat, 0, json(), json()), j, "rotation");
  }

  json root_nodes = json::array({0});
  if (opt.mesh) root_nodes.push_back(J);
  json g = {{"asset", {{"version", "2.0"}, {"generator", opt.generator}}},
            {"scene", 0},
            {"scenes", {{{"name", "bpc"}, {"nodes", root_nodes}}}},
            {"nodes", nodes},
            {"skins", {skin}},
            {"animations", {{{"name", "motion"}, {"samplers", samplers}, {"channels", channels}}}},
            {"accessors", accessors},
            {"bufferViews", views}};
  if (opt.mesh) g["meshes"] = meshes;
  g["extras"] = {{"fps", m.fps}, {"frames", T}, {"units", "metres"}, {"up_axis", "Y"}, {"forward_axis", "Z"}};
  if (!opt.binary) {
    g["buffers"] = {{{"byteLength", buf.bytes().size()},
                     {"uri", "data:application/octet-stream;base64," + detail::base64(buf.bytes())}}};
    return g.dump(1);
  }
  buf.pad();
  g["buffers"] = {{{"byteLength", buf.bytes().size()}}};
  std::string js = g.dump();
  while (js.size() % 4) js += ' ';
  const size_t total = 12 + 8 + js.size() + 8 + buf.bytes().size();
  BPC_CHECK(total < 0xffffffffu, "motion_to_gltf: the GLB would exceed 4 GiB");
  std::string out;
  out.reserve(total);
  detail::put_u32(out, 0x46546C67u);  // "glTF"
  detail::put_u32(out, 2);
  detail::put_u32(out, static_cast<std::uint32_t>(total));
  detail::put_u32(out, static_cast<std::uint32_t>(js.size()));
  detail::put_u32(out, 0x4E4F534Au);  // "JSON"
  out += js;
  detail::put_u32(out, static_cast<std::uint32_t>(buf.bytes().size()));
  detail::put_u32(out, 0x004E4942u);  // "BIN\0"
  out.append(reinterpret_cast<const char*>(buf.bytes().data()), buf.bytes().size());
  return out;
}

}  // namespace skel
}  // namespace bpc
