// bpc/skeleton/json_output.hpp - a motion as JSON (nlohmann-json), for tools, viewers and tests.
//
// {
//   "format": "bpc-motion", "version": 1, "fps": 20, "n_frames": T, "units": "metres", "up_axis": "Y",
//   "joints": [names], "parents": [indices, -1 for the root], "offsets": [[x, y, z] per joint],
//   "rotation_convention": "...", "positions": [[[x, y, z] per joint] per frame],
//   "rotations": [[[w, x, y, z] per joint] per frame]
// }
// Positions are global (metres). Rotations are unit quaternions (w, x, y, z) of the local, parent-relative
// rotations in the world-aligned rest frames of skeleton.json (joint 0 global): FK with "offsets" gives the
// joint positions of an FK-consistent motion.
#pragma once

#include <nlohmann/json.hpp>

#include <string>

#include "bpc/skeleton/features.hpp"
#include "bpc/skeleton/rotation.hpp"
#include "bpc/skeleton/skeleton.hpp"

namespace bpc {
namespace skel {

/// The motion as a JSON object (layout in the file comment). Throws bpc::Error when the motion does not fit
/// the skeleton.
inline nlohmann::json motion_to_json(const Motion& m, const Skeleton& s) {
  m.validate();
  BPC_CHECK(m.n_joints == s.n_joints(), "motion_to_json: the motion has ", m.n_joints, " joints, the skeleton ",
            s.n_joints());
  nlohmann::json j;
  j["format"] = "bpc-motion";
  j["version"] = 1;
  j["fps"] = m.fps;
  j["n_frames"] = m.n_frames;
  j["units"] = "metres";
  j["up_axis"] = "Y";
  j["joints"] = s.names;
  j["parents"] = s.parents;
  nlohmann::json offs = nlohmann::json::array();
  for (const auto& o : m.offsets) offs.push_back({o.x, o.y, o.z});
  j["offsets"] = offs;
  j["rotation_convention"] =
      "unit quaternions (w, x, y, z) of local parent-relative rotations in world-aligned rest frames; joint 0 global";
  nlohmann::json pos = nlohmann::json::array(), rot = nlohmann::json::array();
  for (int t = 0; t < m.n_frames; ++t) {
    nlohmann::json pf = nlohmann::json::array(), rf = nlohmann::json::array();
    for (int k = 0; k < m.n_joints; ++k) {
      const glm::dvec3& p = m.pos(t, k);
      pf.push_back({p.x, p.y, p.z});
      const glm::dquat q = mat_to_quat(m.rot(t, k));
      rf.push_back({q.w, q.x, q.y, q.z});
    }
    pos.push_back(std::move(pf));
    rot.push_back(std::move(rf));
  }
  j["positions"] = std::move(pos);
  j["rotations"] = std::move(rot);
  return j;
}

/// motion_to_json(m, s).dump(indent) (indent -1: compact).
inline std::string motion_to_json_string(const Motion& m, const Skeleton& s, int indent = -1) {
  return motion_to_json(m, s).dump(indent);
}

}  // namespace skel
}  // namespace bpc
