// bpc/skeleton/foot_lock.hpp - IK-free foot-skating clean-up of a recovered motion (issue 9).
//
// A generated motion's feet glide when the predicted root velocity and the leg motion disagree. The clean-up
// keeps every joint rotation as generated and moves only the root on the ground plane: while a foot is in
// contact, its horizontal position is pinned where the contact began, and the whole body is translated by
// the correction that keeps it there (both feet in contact: the mean of their corrections). Between contacts
// the accumulated correction carries over, so the body travels on from where the planted steps put it. The
// correction is smoothed over a few frames so that hand-overs between feet do not pop, and, optionally, the
// body is lifted where the lowest foot joint would go below the floor (y = 0).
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
  double max_contact_height = 0.08;  ///< a contact flag counts only with the foot joint this close to the floor (m)
  int smooth_frames = 2;             ///< half-width of the moving average applied to the correction (frames)
  bool floor = true;                 ///< lift the body where the lowest foot joint is below y = 0
};

/// Pins contact feet (see the file comment). `contacts` [T * n_contact] as foot_contacts(features) for the
/// skeleton's contact joints (Foot_L, Toes_L, Foot_R, Toes_R: the first two are the left foot, the last two
/// the right). Changes m.positions only (every joint of a frame by the same offset). Throws bpc::Error when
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
  // per side: in contact at t, and the horizontal position of its (first) contact joint that is in contact
  auto side_contact = [&](int t, int side, glm::dvec2& where) {
    for (int k = 2 * side; k < 2 * side + 2; ++k) {
      const glm::dvec3& p = m.pos(t, s.contact_joints[k]);
      if (contacts[static_cast<size_t>(t) * nc + k] && p.y < opt.max_contact_height) {
        where = glm::dvec2(p.x, p.z);
        return k;
      }
    }
    return -1;
  };
  std::vector<glm::dvec2> corr(T, glm::dvec2(0.0));
  glm::dvec2 anchor[2];
  int anchor_joint[2] = {-1, -1};
  for (int t = 0; t < T; ++t) {
    const glm::dvec2 prev = t > 0 ? corr[t - 1] : glm::dvec2(0.0);
    glm::dvec2 where[2];
    int joint[2];
    for (int side = 0; side < 2; ++side) {
      joint[side] = side_contact(t, side, where[side]);
      if (joint[side] != anchor_joint[side]) anchor_joint[side] = -1;  // lifted, or the toe takes over
    }
    // feet that stay planted set this frame's correction; a foot that lands is pinned where that
    // correction puts it (so a landing never moves the body)
    glm::dvec2 sum(0.0);
    int n = 0;
    for (int side = 0; side < 2; ++side)
      if (anchor_joint[side] >= 0) {
        sum += anchor[side] - where[side];
        ++n;
      }
    const glm::dvec2 base = n ? sum / static_cast<double>(n) : prev;
    for (int side = 0; side < 2; ++side)
      if (joint[side] >= 0 && anchor_joint[side] < 0) {
        anchor[side] = where[side] + base;
        anchor_joint[side] = joint[side];
      }
    corr[t] = base;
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
      double lowest = m.pos(t, s.contact_joints[0]).y;
      for (int k = 1; k < nc; ++k) lowest = std::min(lowest, m.pos(t, s.contact_joints[k]).y);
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
