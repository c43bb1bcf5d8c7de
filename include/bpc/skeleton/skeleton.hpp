// bpc/skeleton/skeleton.hpp - the feature skeleton of data/skeleton.json (THE single definition shared with
// tools/bpc_ref/skeleton.py) and the view of the feature layout.
//
// 21 joints, Hips = joint 0, parents before children; offsets in metres in world-aligned rest frames (T-pose,
// facing +Z, Y up, the character's left at +X); 257-dim features in named groups (root_rot_vel, root_lin_vel_xz,
// root_height, ric, rot6d, local_vel, foot_contact, root_rot6d); fps 20. The Bandai BVH's joint_Root is not a
// feature joint (see bvh.hpp). Everything here is read from the JSON; no size is a constant in code.
#pragma once

#include <glm/glm.hpp>
#include <nlohmann/json.hpp>

#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "bpc/core/error.hpp"
#include "bpc/core/io.hpp"
#include "bpc/phase/parts.hpp"

namespace bpc {
namespace skel {

/// One named slice [start, end) of the feature vector.
struct FeatureSlice {
  std::string name;
  int start = 0;
  int end = 0;
  /// Number of channels of the slice.
  int size() const { return end - start; }
};

/// The feature layout: named, contiguous slices covering [0, dim).
class FeatureLayout {
 public:
  FeatureLayout() = default;
  /// Builds the layout; throws bpc::Error when the slices are not contiguous from 0 or overlap.
  explicit FeatureLayout(std::vector<FeatureSlice> slices) : slices_(std::move(slices)) {
    int at = 0;
    for (const auto& s : slices_) {
      BPC_CHECK(s.start == at && s.end > s.start, "feature layout: group '", s.name, "' is [", s.start, ", ", s.end,
                "), expected to start at ", at);
      at = s.end;
    }
    dim_ = at;
  }
  /// Total feature width.
  int dim() const { return dim_; }
  /// All slices in order.
  const std::vector<FeatureSlice>& slices() const { return slices_; }
  /// True when a group of that name exists.
  bool has(const std::string& name) const {
    for (const auto& s : slices_)
      if (s.name == name) return true;
    return false;
  }
  /// The slice `name`; throws bpc::Error listing the known groups when absent.
  const FeatureSlice& at(const std::string& name) const {
    for (const auto& s : slices_)
      if (s.name == name) return s;
    std::string known;
    for (const auto& s : slices_) known += (known.empty() ? "" : ", ") + s.name;
    fail("feature layout: no group '", name, "' (known: ", known, ")");
  }

 private:
  std::vector<FeatureSlice> slices_;
  int dim_ = 0;
};

/// Read-only feature skeleton (skeleton.json).
class Skeleton {
 public:
  std::string path;                        ///< where it was loaded from (used in messages)
  int version = 0;                         ///< skeleton.json "version"
  std::vector<std::string> names;          ///< joint names, joint 0 = Hips
  std::vector<int> parents;                ///< parent index, -1 for joint 0
  std::vector<glm::dvec3> offsets;         ///< rest offsets (metres, world-aligned rest frames)
  double fps = 20;                         ///< feature frame rate
  int max_frames = 0, min_frames = 0;      ///< clip-length limits of the training data (0 when absent)
  FeatureLayout layout;                    ///< named feature groups
  std::vector<int> contact_joints;         ///< foot-contact joints (Foot_L, Toes_L, Foot_R, Toes_R)
  double contact_threshold = 0;            ///< squared per-frame displacement (m^2) below which a foot is in contact
  std::vector<int> face_joints;            ///< r_hip, l_hip, r_shoulder, l_shoulder (heading)
  std::vector<std::string> part_order;     ///< body parts in manifold order
  std::map<std::string, std::vector<int>> part_joints;            ///< body part -> joint indices
  std::map<std::string, std::string> part_aliases;                ///< alias -> body part
  std::map<std::string, std::vector<std::string>> part_groups;    ///< group -> body parts
  std::vector<glm::dmat3> bind;            ///< bvh_bind_rotations A_j (Bandai frame -> world-aligned frame)
  std::string bvh_source_root = "joint_Root";  ///< the Bandai root that is not a feature joint
  std::vector<int> mirror;                 ///< mirror joint map (left <-> right)

  /// Number of joints J.
  int n_joints() const { return static_cast<int>(names.size()); }
  /// Feature width D.
  int feature_dim() const { return layout.dim(); }
  /// Index of a joint, or -1 when there is none of that name.
  int find_joint(const std::string& name) const {
    for (int j = 0; j < n_joints(); ++j)
      if (names[j] == name) return j;
    return -1;
  }
  /// Index of a joint; throws bpc::Error naming the skeleton when absent.
  int joint_index(const std::string& name) const {
    const int j = find_joint(name);
    BPC_CHECK(j >= 0, "skeleton '", path, "': no joint '", name, "'");
    return j;
  }

  /// The body parts for the phase module (parts in manifold order, aliases, groups of skeleton.json).
  phase::BodyParts body_parts() const { return phase::BodyParts(part_order, part_aliases, part_groups); }

  /// Feature indices of the root-frame velocities (local_vel group) of a body part's joints, x y z per
  /// joint in the JSON's joint order: the phase extractor's input (train.py part_feature_indices).
  std::vector<int> part_feature_indices(const std::string& part) const {
    auto it = part_joints.find(part);
    BPC_CHECK(it != part_joints.end(), "skeleton '", path, "': no body part '", part, "'");
    const int start = layout.at("local_vel").start;
    std::vector<int> idx;
    for (int j : it->second)
      for (int c = 0; c < 3; ++c) idx.push_back(start + 3 * j + c);
    return idx;
  }

  /// Reads skeleton.json. Throws bpc::Error naming the file for a missing file, bad JSON, a missing key
  /// ("missing key 'joints'"), a wrongly typed value or inconsistent contents.
  static Skeleton load(const std::string& file) {
    return parse(read_regular_file(file, kMaxJsonFileBytes, "skeleton '" + file + "'"), file);
  }

  /// Parses skeleton.json text; `label` names it in messages.
  static Skeleton parse(const std::string& text, const std::string& label) {
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(text);
    } catch (const nlohmann::json::exception& e) {
      fail("skeleton '", label, "': bad JSON: ", e.what());
    }
    return from_json(j, label);
  }

  /// Builds the skeleton from parsed JSON (validation as load()).
  static Skeleton from_json(const nlohmann::json& d, const std::string& label) {
    Skeleton s;
    s.path = label;
    BPC_CHECK(d.is_object(), "skeleton '", label, "': the top level must be an object");
    auto req = [&](const nlohmann::json& obj, const char* key, const std::string& where) -> const nlohmann::json& {
      BPC_CHECK(obj.is_object() && obj.contains(key), "skeleton '", label, "': missing key '", where, key, "'");
      return obj.at(key);
    };
    std::string key;
    try {
      key = "version";
      s.version = req(d, "version", "").get<int>();
      key = "joints";
      s.names = req(d, "joints", "").get<std::vector<std::string>>();
      key = "parents";
      s.parents = req(d, "parents", "").get<std::vector<int>>();
      key = "offsets";
      for (const auto& o : req(d, "offsets", "")) {
        auto v = o.get<std::vector<double>>();
        BPC_CHECK(v.size() == 3, "skeleton '", label, "': every offset needs 3 numbers");
        s.offsets.emplace_back(v[0], v[1], v[2]);
      }
      key = "fps";
      s.fps = req(d, "fps", "").get<double>();
      s.max_frames = d.value("max_frames", 0);
      s.min_frames = d.value("min_frames", 0);
      key = "feature_groups";
      std::vector<FeatureSlice> slices;
      for (const auto& g : req(d, "feature_groups", ""))
        slices.push_back({req(g, "name", "feature_groups[].").get<std::string>(),
                          req(g, "start", "feature_groups[].").get<int>(), req(g, "end", "feature_groups[].").get<int>()});
      s.layout = FeatureLayout(slices);
      key = "feature_dim";
      const int fd = req(d, "feature_dim", "").get<int>();
      BPC_CHECK(fd == s.layout.dim(), "skeleton '", label, "': feature_dim ", fd, " but the groups cover ", s.layout.dim());
      key = "foot_contact";
      const auto& fc = req(d, "foot_contact", "");
      for (const auto& n : req(fc, "joints", "foot_contact.").get<std::vector<std::string>>())
        s.contact_joints.push_back(s.joint_index(n));
      s.contact_threshold = req(fc, "threshold", "foot_contact.").get<double>();
      key = "face_joints";
      for (const auto& n : req(d, "face_joints", "").get<std::vector<std::string>>()) s.face_joints.push_back(s.joint_index(n));
      key = "body_parts";
      for (const auto& [p, list] : req(d, "body_parts", "").items()) {
        std::vector<int> idx;
        for (const auto& n : list.get<std::vector<std::string>>()) idx.push_back(s.joint_index(n));
        s.part_joints[p] = idx;
      }
      key = "body_part_order";
      s.part_order = req(d, "body_part_order", "").get<std::vector<std::string>>();
      key = "body_part_aliases";
      s.part_aliases = req(d, "body_part_aliases", "").get<std::map<std::string, std::string>>();
      key = "body_part_groups";
      s.part_groups = req(d, "body_part_groups", "").get<std::map<std::string, std::vector<std::string>>>();
      key = "bvh_bind_rotations";
      for (const auto& m : req(d, "bvh_bind_rotations", "")) {
        auto rows = m.get<std::vector<std::vector<double>>>();
        BPC_CHECK(rows.size() == 3 && rows[0].size() == 3 && rows[1].size() == 3 && rows[2].size() == 3, "skeleton '",
                  label, "': every bvh_bind_rotations entry must be 3 x 3");
        glm::dmat3 a(1.0);
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c) a[c][r] = rows[r][c];
        s.bind.push_back(a);
      }
      key = "bvh_source_root";
      s.bvh_source_root = d.value("bvh_source_root", std::string("joint_Root"));
      if (d.contains("mirror")) s.mirror = d.at("mirror").value("joint_map", std::vector<int>{});
    } catch (const nlohmann::json::exception& e) {
      fail("skeleton '", label, "': bad value of '", key, "': ", e.what());
    }
    s.validate();
    return s;
  }

  /// Checks the internal consistency (sizes of every per-joint list, parent order, group widths);
  /// throws bpc::Error naming the skeleton and the problem.
  void validate() const {
    const int J = n_joints();
    BPC_CHECK(J >= 2, "skeleton '", path, "': needs at least 2 joints");
    BPC_CHECK(static_cast<int>(parents.size()) == J && static_cast<int>(offsets.size()) == J &&
                  static_cast<int>(bind.size()) == J,
              "skeleton '", path, "': joints, parents, offsets and bvh_bind_rotations must have ", J, " entries (have ",
              parents.size(), ", ", offsets.size(), ", ", bind.size(), ")");
    BPC_CHECK(parents[0] == -1, "skeleton '", path, "': joint 0 must be the root (parent -1)");
    for (int j = 1; j < J; ++j)
      BPC_CHECK(parents[j] >= 0 && parents[j] < j, "skeleton '", path, "': joint ", names[j], " has parent ", parents[j],
                " (parents must come first)");
    BPC_CHECK(fps > 0, "skeleton '", path, "': fps must be positive");
    const std::pair<const char*, int> sizes[] = {{"root_rot_vel", 1}, {"root_lin_vel_xz", 2}, {"root_height", 1},
                                                 {"ric", 3 * (J - 1)},  {"rot6d", 6 * (J - 1)},   {"local_vel", 3 * J},
                                                 {"foot_contact", static_cast<int>(contact_joints.size())},
                                                 {"root_rot6d", 6}};
    for (const auto& [g, n] : sizes) {
      BPC_CHECK(layout.has(g), "skeleton '", path, "': missing feature group '", g, "'");
      BPC_CHECK(layout.at(g).size() == n, "skeleton '", path, "': feature group '", g, "' has ", layout.at(g).size(),
                " channels, expected ", n);
    }
    BPC_CHECK(face_joints.size() == 4, "skeleton '", path, "': face_joints needs 4 joints (r_hip, l_hip, r_shoulder, l_shoulder)");
    for (const auto& p : part_order)
      BPC_CHECK(part_joints.count(p), "skeleton '", path, "': body part '", p, "' of body_part_order has no joints");
  }
};

}  // namespace skel
}  // namespace bpc
