// bpc/skeleton/foot_lock.hpp - IK-free foot-skating clean-up of a recovered motion (issue 9).
//
// A generated motion's feet glide when the predicted root velocity and the leg motion disagree. The clean-up
// keeps every joint rotation as generated and moves only the root on the ground plane: while a foot is in
// contact, its horizontal position (the skeleton posed by the joint rotations from the root position, as BVH
// and glTF show it) is pinned where the contact began, and the whole body is translated by
// the correction that keeps it there. With both feet in contact the one planted first holds the body; when it
// lifts, the other takes over where it stood. Between contacts the accumulated correction carries over, so
// the body travels on from where the planted steps put it. The correction is smoothed over +-1 frame, and,
// optionally, the body is lifted where the lowest foot joint would go below the floor (y = 0).
//
// Contacts come from the model's own foot-contact channels (features_to_motion's features, > 0.5), counted
// only while the foot is near the floor (max_contact_height). Switchable per generation
// (GenerateParams::foot_lock, CLI --no-foot-lock); off = the motion exactly as decoded.
#pragma once

#include <glm/glm.hpp>

#include <algorithm>
#include <vector>

#include "bpc/core/error.hpp"
#include "bpc/skeleton/features.hpp"
#include "bpc/skeleton/skeleton.hpp"

namespace bpc {
namespace skel {

/// Settings of foot_lock (the defaults are what the pipeline uses).
struct FootLockOptions {
  double max_contact_height = 0.08;  ///< a contact flag counts only with the foot's lowest contact joint this close to the floor (m)
  int smooth_frames = 1;             ///< half-width of the moving average applied to the correction (frames)
  bool floor = true;                 ///< lift the body where the lowest foot joint is below y = 0
};

/// Pins contact feet (see the file comment). `contacts` [T * n_contact] as foot_contacts(features) for the
/// skeleton's contact joints (Foot_L, Toes_L, Foot_R, Toes_R: the first two are the left foot, the last two
/// the right). The feet are posed from m.rotations, m.offsets and the root's m.positions (as features_to_motion
/// gives them). Changes m.positions only (every joint of a frame by the same offset). Throws bpc::Error when
/// the sizes do not match.
inline void foot_lock(Motion& m, const Skeleton& s, const std::vector<bool>& contacts,
                      const FootLockOptions& opt = FootLockOptions()) {
  const int T = m.n_frames, J = m.n_joints;
  const int nc = static_cast<int>(s.contact_joints.size());
  BPC_CHECK(nc == 4, "foot_lock: the skeleton has ", nc, " contact joints, expected 4 (Foot/Toes, left then right)");
  BPC_CHECK(contacts.size() == static_cast<size_t>(T) * nc, "foot_lock: ", contacts.size(),
            " contact flags for ", T, " frames x ", nc, " joints");
  BPC_CHECK(static_cast<int>(m.positions.size()) == T * J, "foot_lock: motion has ", m.positions.size(),
            " positions for ", T, " x ", J);
  if (T < 2) return;
  // The feet pinned are those of the skeleton posed by the rotations from the root position (forward
  // kinematics: what BVH and glTF show). A generated motion's feature positions (recover_from_ric) put the feet
  // a little elsewhere, and pinning those left the feet of the written animation gliding (issue 9).
  BPC_CHECK(static_cast<int>(m.rotations.size()) == T * J && static_cast<int>(m.offsets.size()) == J,
            "foot_lock: motion has ", m.rotations.size(), " rotations and ", m.offsets.size(), " offsets for ", T,
            " x ", J);
  const std::vector<glm::dvec3> posed = fk_positions(m, s);
  auto posed_at = [&](int t, int j) -> const glm::dvec3& { return posed[static_cast<size_t>(t) * J + j]; };
  // per side: in contact at t (a flagged contact joint, with the foot's lowest joint near the floor: the ankle
  // stands ~8 cm above it while the toes are down), and the horizontal position of its first flagged joint
  auto side_contact = [&](int t, int side, glm::dvec2& where) {
    const double low = std::min(posed_at(t, s.contact_joints[2 * side]).y, posed_at(t, s.contact_joints[2 * side + 1]).y);
    if (low >= opt.max_contact_height) return -1;
    for (int k = 2 * side; k < 2 * side + 2; ++k)
      if (contacts[static_cast<size_t>(t) * nc + k]) {
        const glm::dvec3& p = posed_at(t, s.contact_joints[k]);
        where = glm::dvec2(p.x, p.z);
        return k;
      }
    return -1;
  };
  std::vector<glm::dvec2> corr(T, glm::dvec2(0.0));
  glm::dvec2 anchor[2];
  int anchor_joint[2] = {-1, -1}, landed[2] = {0, 0};
  int holder = -1;  // the foot whose pin sets the correction
  glm::dvec2 last_where[2] = {glm::dvec2(0.0), glm::dvec2(0.0)};
  for (int t = 0; t < T; ++t) {
    const glm::dvec2 prev = t > 0 ? corr[t - 1] : glm::dvec2(0.0);
    glm::dvec2 where[2] = {glm::dvec2(0.0), glm::dvec2(0.0)};
    int joint[2];
    for (int side = 0; side < 2; ++side) {
      joint[side] = side_contact(t, side, where[side]);
      if (joint[side] != anchor_joint[side]) anchor_joint[side] = -1;  // lifted, or the toe takes over
    }
    // The foot planted first holds the body (both planted: the mean of two pins let both slide by half the
    // generated legs' disagreement). When it lifts, the other foot takes over where it stood the frame
    // before, so the foot does not jump; a foot that lands is pinned where the correction puts it, so a
    // landing never moves the body.
    int h = -1;
    if (anchor_joint[0] >= 0 && anchor_joint[1] >= 0)
      h = landed[0] <= landed[1] ? 0 : 1;
    else if (anchor_joint[0] >= 0 || anchor_joint[1] >= 0)
      h = anchor_joint[0] >= 0 ? 0 : 1;
    if (h >= 0 && holder >= 0 && h != holder) anchor[h] = last_where[h] + prev;  // where it stood last frame
    holder = h;
    const glm::dvec2 base = h >= 0 ? anchor[h] - where[h] : prev;
    for (int side = 0; side < 2; ++side)
      if (joint[side] >= 0 && anchor_joint[side] < 0) {
        anchor[side] = where[side] + base;
        anchor_joint[side] = joint[side];
        landed[side] = t;
      }
    corr[t] = base;
    last_where[0] = where[0];
    last_where[1] = where[1];
  }
  // smooth the correction (edges: shorter windows), then apply it to every joint
  std::vector<glm::dvec2> smooth(T);
  for (int t = 0; t < T; ++t) {
    const int a = std::max(0, t - opt.smooth_frames), b = std::min(T - 1, t + opt.smooth_frames);
    glm::dvec2 acc(0.0);
    for (int u = a; u <= b; ++u) acc += corr[u];
    smooth[t] = acc / static_cast<double>(b - a + 1);
  }
  for (int t = 0; t < T; ++t) {
    double lift = 0.0;
    if (opt.floor) {
      double lowest = posed_at(t, s.contact_joints[0]).y;
      for (int k = 1; k < nc; ++k) lowest = std::min(lowest, posed_at(t, s.contact_joints[k]).y);
      lift = std::max(0.0, -lowest);
    }
    for (int j = 0; j < J; ++j) {
      glm::dvec3& p = m.pos(t, j);
      p.x += smooth[t].x;
      p.z += smooth[t].y;
      p.y += lift;
    }
  }
}

}  // namespace skel
}  // namespace bpc
