// bpc/skeleton/foot_lock.hpp - foot-skating clean-up of a recovered motion (issue 9).
//
// A generated motion's feet glide when the predicted root velocity and the leg motion disagree. The clean-up
// works in two stages on the skeleton as the joint rotations pose it from the root position (what BVH and
// glTF show):
//
// 1. The root on the ground plane. While a foot is in contact, its horizontal position is pinned where the
//    contact began, and the whole body is translated by the correction that keeps it there. With both feet in
//    contact the one planted first holds the body; when it lifts, the other takes over where it stood. Between
//    contacts the accumulated correction carries over, so the body travels on from where the planted steps put
//    it. The correction is smoothed over +-smooth_frames, so that the body does not take the generated root's
//    jerk (pinning exactly through the root alone doubled the jitter).
// 2. The legs (leg_ik, default on). What stage 1 leaves - the smoothing's residual, and in double support the
//    other foot's disagreement with the holder - is taken up by two-bone IK of the hip and knee rotations: each
//    contact foot is put exactly where it was pinned, its global orientation kept (so the toes follow the
//    ankle), the knee bending in the leg's own plane. When a foot lifts, what IK had moved it by fades out over
//    release_frames (smoothstep), so a release does not pop. A pin that would need more than max_ik_shift is
//    let go (a contact the legs cannot reach: the prediction was wrong, e.g. a shuffle whose feet never lift);
//    the foot then fades back to where the motion puts it before it may be pinned again, so the legs never
//    hold it stretched at the limit. Only the two legs' rotations change.
//
// Optionally, the body is lifted where the lowest foot joint would go below the floor (y = 0).
//
// Contacts come from the model's own foot-contact channels (features_to_motion's features, > 0.5), counted
// only while the foot is near the floor (max_contact_height). Switchable per generation
// (GenerateParams::foot_lock, CLI --no-foot-lock); off = the motion exactly as decoded.
#pragma once

#include <glm/glm.hpp>

#include <algorithm>
#include <cmath>
#include <vector>

#include "bpc/core/error.hpp"
#include "bpc/skeleton/features.hpp"
#include "bpc/skeleton/rotation.hpp"
#include "bpc/skeleton/skeleton.hpp"

namespace bpc {
namespace skel {

/// Settings of foot_lock (the defaults are what the pipeline uses).
struct FootLockOptions {
  double max_contact_height = 0.08;  ///< a contact flag counts only with the foot's lowest contact joint this close to the floor (m)
  int smooth_frames = 2;             ///< half-width of the moving average applied to the root correction (frames)
  bool floor = true;                 ///< lift the body where the lowest foot joint is below y = 0
  bool leg_ik = true;                ///< stage 2: the legs' IK puts each contact foot exactly on its pin
  int release_frames = 4;            ///< frames over which IK's shift of a lifted foot fades out
  double max_ik_shift = 0.15;        ///< a pin further than this from the foot (m, horizontal) is let go
};

namespace detail {
// Two-bone IK of one leg at one frame: rotates the hip joint (`hip`, child of a joint whose global rotation is
// `parent_global`) and the knee so that the ankle moves to `target`, the ankle's global rotation unchanged.
// `pos` / `glob`: the frame's FK positions and global rotations of the chain's joints (indexed by joint);
// updates m's local rotations of hip, knee and ankle and `pos` of every joint below the hip.
inline void two_bone_ik(Motion& m, int t, const std::vector<int>& below_hip, int hip, int knee, int ankle,
                        const glm::dmat3& parent_global, const glm::dvec3& forward, const glm::dvec3& target,
                        std::vector<glm::dvec3>& pos, std::vector<glm::dmat3>& glob) {
  const glm::dvec3 H = pos[hip], K = pos[knee], A = pos[ankle];
  const double l1 = glm::length(K - H), l2 = glm::length(A - K);
  // the reachable hip-ankle distances, kept 1e-6 off the straight and the folded leg; a leg whose shorter bone is
  // under about 5e-7 m has no such range (std::clamp would get lo > hi): it is left as it is, like a zero bone
  const double reach_lo = std::abs(l1 - l2) + 1e-6, reach_hi = (l1 + l2) * (1.0 - 1e-6);
  if (l1 < 1e-9 || l2 < 1e-9 || !(reach_lo < reach_hi)) return;
  const double d = std::clamp(glm::length(target - H), reach_lo, reach_hi);
  // (i) the knee angle that gives |ankle - hip| = d, turning the shin in the leg's plane
  const double cur = std::acos(std::clamp(glm::dot(glm::normalize(H - K), glm::normalize(A - K)), -1.0, 1.0));
  const double want = std::acos(std::clamp((l1 * l1 + l2 * l2 - d * d) / (2 * l1 * l2), -1.0, 1.0));
  glm::dvec3 n = glm::cross(K - H, A - K);
  glm::dmat3 bend(1.0);
  if (std::abs(want - cur) > 1e-12) {
    const bool straight = glm::length(n) < 1e-9 * l1 * l2 || cur > M_PI - 0.05;
    if (straight) n = glm::cross(glob[hip] * glm::dvec3(0, 0, 1), glob[hip] * glm::dvec3(0, 1, 0));
    n = glm::normalize(n);
    const glm::dmat3 r_pos = axis_angle(n, want - cur), r_neg = axis_angle(n, cur - want);
    const glm::dvec3 a_pos = K + r_pos * (A - K), a_neg = K + r_neg * (A - K);
    if (straight)  // a straight leg bends as a knee does: the shin goes back, the knee forward
      bend = glm::dot(a_pos - A, forward) < glm::dot(a_neg - A, forward) ? r_pos : r_neg;
    else
      bend = std::abs(glm::length(a_pos - H) - d) <= std::abs(glm::length(a_neg - H) - d) ? r_pos : r_neg;
  }
  // (ii) the whole leg turned about the hip so that the ankle points at the target
  const glm::dvec3 bent_ankle = K + bend * (A - K);
  const glm::dmat3 swing = rotation_between(bent_ankle - H, target - H);
  const glm::dmat3 ankle_global = glob[ankle];
  glob[hip] = swing * glob[hip];
  glob[knee] = swing * bend * glob[knee];
  m.rot(t, hip) = glm::transpose(parent_global) * glob[hip];
  m.rot(t, knee) = glm::transpose(glob[hip]) * glob[knee];
  m.rot(t, ankle) = glm::transpose(glob[knee]) * ankle_global;
  // every joint below the hip turns with the leg about the hip (the foot's own orientation is kept, so its
  // joints below the ankle move with the ankle)
  const glm::dvec3 new_knee = H + swing * (K - H), new_ankle = H + swing * (bent_ankle - H);
  for (int j : below_hip) {
    if (j == knee) pos[j] = new_knee;
    else if (j == ankle) pos[j] = new_ankle;
    else pos[j] += new_ankle - A;
  }
}

// The two legs' hip-knee-ankle chains of the skeleton (the ankle: the foot's first contact joint), with every
// joint below each hip. Throws bpc::Error when a contact joint does not hang from such a chain (checked before
// foot_lock changes anything, so an error leaves the motion as it was).
struct LegChain { int hip, knee, ankle; std::vector<int> below_hip; };
inline void leg_chains(const Skeleton& s, LegChain (&legs)[2]) {
  const int J = s.n_joints();
  auto descends_from = [&](int j, int a) {
    for (int p = s.parents[j]; p >= 0; p = s.parents[p])
      if (p == a) return true;
    return false;
  };
  for (int side = 0; side < 2; ++side) {
    LegChain& g = legs[side];
    g.ankle = s.contact_joints[2 * side];
    g.knee = s.parents[g.ankle];
    g.hip = g.knee >= 0 ? s.parents[g.knee] : -1;
    BPC_CHECK(g.hip > 0, "foot_lock: joint '", s.names[g.ankle], "' has no hip and knee above it for the legs' IK");
    // IK turns the thigh and the shin and keeps the foot's orientation: below the hip there may be only the
    // knee, the ankle and what hangs from the ankle
    g.below_hip.clear();
    for (int j = 0; j < J; ++j) {
      if (!descends_from(j, g.hip)) continue;
      BPC_CHECK(j == g.knee || j == g.ankle || descends_from(j, g.ankle), "foot_lock: joint '", s.names[j],
                "' hangs from the leg above the ankle '", s.names[g.ankle], "'; the legs' IK needs a hip-knee-ankle chain");
      g.below_hip.push_back(j);
    }
  }
}

// Stage 2 of foot_lock (file comment): per side, the pin of each contact and the shift IK must give the foot
// (fading out after a release); then two-bone IK per frame on `placed` (the posed skeleton after stage 1,
// updated) and the same change of the chain's joints in m.positions.
// `contact_joint` / `contact_where` [T * 2]: stage 1's contacts per frame and side (the pinned joint or -1, its
// horizontal position before stage 1's correction `root_shift`).
inline void pin_with_leg_ik(Motion& m, const Skeleton& s, const LegChain (&legs)[2], std::vector<glm::dvec3>& placed,
                            const FootLockOptions& opt, const std::vector<int>& contact_joint,
                            const std::vector<glm::dvec2>& contact_where, const std::vector<glm::dvec2>& root_shift) {
  const int T = m.n_frames, J = m.n_joints;
  // the horizontal shift each foot needs, per frame and side
  std::vector<glm::dvec2> shift(static_cast<size_t>(T) * 2, glm::dvec2(0.0));
  for (int side = 0; side < 2; ++side) {
    int pinned = -1, since_release = 0, cooldown = 0;
    glm::dvec2 target(0.0), carried(0.0), released(0.0);
    for (int t = 0; t < T; ++t) {
      const int k = contact_joint[static_cast<size_t>(t) * 2 + side];
      const glm::dvec2 where = contact_where[static_cast<size_t>(t) * 2 + side] + root_shift[t];  // where stage 1 put it
      if (k >= 0 && k != pinned && cooldown == 0) {  // a new pin (or the toe takes over): where the foot is shown now
        target = where + carried;
        pinned = k;
      }
      bool let_go = false;
      if (pinned >= 0 && k == pinned) {
        const glm::dvec2 r = target - where;
        if (glm::length(r) <= opt.max_ik_shift) {
          carried = r;
          shift[static_cast<size_t>(t) * 2 + side] = r;
          continue;
        }
        let_go = true;
      }
      if (pinned >= 0) {  // lifted, or let go: fade out what IK moved it by
        pinned = -1;
        released = carried;
        since_release = 0;
        // a foot let go slides back to where the motion puts it before it may be pinned again (else the legs
        // would hold it at max_ik_shift, stretched, while the contact lasts)
        if (let_go) cooldown = opt.release_frames + 1;
      }
      ++since_release;
      if (cooldown > 0) --cooldown;
      const double u = std::min(1.0, static_cast<double>(since_release) / std::max(1, opt.release_frames + 1));
      carried = released * (1.0 - u * u * (3.0 - 2.0 * u));
      shift[static_cast<size_t>(t) * 2 + side] = carried;
    }
  }
  std::vector<glm::dvec3> pos(J), before(J);
  std::vector<glm::dmat3> glob(J);
  for (int t = 0; t < T; ++t) {
    glm::dvec3* frame = &placed[static_cast<size_t>(t) * J];
    bool any = false;
    for (int side = 0; side < 2; ++side) any |= glm::length(shift[static_cast<size_t>(t) * 2 + side]) > 1e-9;
    if (!any) continue;
    for (int j = 0; j < J; ++j) {
      pos[j] = frame[j];
      glob[j] = s.parents[j] < 0 ? m.rot(t, j) : glob[s.parents[j]] * m.rot(t, j);
    }
    const glm::dvec3 forward = glob[0] * glm::dvec3(0, 0, 1);  // the rest pose faces +Z
    for (int side = 0; side < 2; ++side) {
      const glm::dvec2 r = shift[static_cast<size_t>(t) * 2 + side];
      if (glm::length(r) <= 1e-9) continue;
      const LegChain& g = legs[side];
      before = pos;
      two_bone_ik(m, t, g.below_hip, g.hip, g.knee, g.ankle, glob[s.parents[g.hip]], forward,
                  pos[g.ankle] + glm::dvec3(r.x, 0.0, r.y), pos, glob);
      for (int j : g.below_hip) m.pos(t, j) += pos[j] - before[j];
    }
    for (int j = 0; j < J; ++j) frame[j] = pos[j];
  }
}
}  // namespace detail

/// Pins contact feet (see the file comment). `contacts` [T * n_contact] as foot_contacts(features) for the
/// skeleton's contact joints (Foot_L, Toes_L, Foot_R, Toes_R: the first two are the left foot, the last two
/// the right). The feet are posed from m.rotations, m.offsets and the root's m.positions (as features_to_motion
/// gives them). Stage 1 moves every joint of a frame in m.positions by the same offset; stage 2 (opt.leg_ik)
/// changes the local rotations of the legs' hip, knee and ankle joints and moves those joints (and the toes) in
/// m.positions by what the IK moved them in the posed skeleton. Nothing else changes. Throws bpc::Error when the
/// sizes do not match, when an option is out of range (negative frame counts, a non-finite length, a negative
/// max_ik_shift), or, with leg_ik, when a contact joint does not hang from a hip-knee-ankle chain.
inline void foot_lock(Motion& m, const Skeleton& s, const std::vector<bool>& contacts,
                      const FootLockOptions& opt = FootLockOptions()) {
  const int T = m.n_frames, J = m.n_joints;
  const int nc = static_cast<int>(s.contact_joints.size());
  BPC_CHECK(m.n_joints == s.n_joints(), "foot_lock: motion has ", m.n_joints, " joints, the skeleton ",
            s.n_joints());
  BPC_CHECK(nc == 4, "foot_lock: the skeleton has ", nc, " contact joints, expected 4 (Foot/Toes, left then right)");
  BPC_CHECK(contacts.size() == static_cast<size_t>(T) * nc, "foot_lock: ", contacts.size(),
            " contact flags for ", T, " frames x ", nc, " joints");
  BPC_CHECK(static_cast<int>(m.positions.size()) == T * J, "foot_lock: motion has ", m.positions.size(),
            " positions for ", T, " x ", J);
  BPC_CHECK(std::isfinite(opt.max_contact_height) && opt.smooth_frames >= 0 && opt.release_frames >= 0 &&
                std::isfinite(opt.max_ik_shift) && opt.max_ik_shift >= 0,
            "foot_lock: bad options (max_contact_height ", opt.max_contact_height, ", smooth_frames ", opt.smooth_frames,
            ", release_frames ", opt.release_frames, ", max_ik_shift ", opt.max_ik_shift,
            "): the frame counts must be >= 0, the lengths finite and max_ik_shift >= 0");
  detail::LegChain legs[2];
  if (opt.leg_ik) detail::leg_chains(s, legs);  // before anything changes: an error leaves m as it was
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
  std::vector<int> contact_joint(static_cast<size_t>(T) * 2, -1);  // per frame and side, for stage 2 too
  std::vector<glm::dvec2> contact_where(static_cast<size_t>(T) * 2, glm::dvec2(0.0));
  glm::dvec2 anchor[2];
  int anchor_joint[2] = {-1, -1}, landed[2] = {0, 0};
  int holder = -1;  // the foot whose pin sets the correction
  glm::dvec2 last_where[2] = {glm::dvec2(0.0), glm::dvec2(0.0)};
  for (int t = 0; t < T; ++t) {
    const glm::dvec2 prev = t > 0 ? corr[t - 1] : glm::dvec2(0.0);
    glm::dvec2 where[2] = {glm::dvec2(0.0), glm::dvec2(0.0)};
    int joint[2];
    for (int side = 0; side < 2; ++side) {
      joint[side] = contact_joint[static_cast<size_t>(t) * 2 + side] = side_contact(t, side, where[side]);
      contact_where[static_cast<size_t>(t) * 2 + side] = where[side];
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
  // smooth the correction (edges: shorter windows)
  std::vector<glm::dvec2> smooth(T);
  for (int t = 0; t < T; ++t) {
    const int a = std::max(0, t - opt.smooth_frames), b = std::min(T - 1, t + opt.smooth_frames);
    glm::dvec2 acc(0.0);
    for (int u = a; u <= b; ++u) acc += corr[u];
    smooth[t] = acc / static_cast<double>(b - a + 1);
  }
  // stage 1 applied: every joint of a frame moved by the frame's correction (both the motion's positions and
  // the posed skeleton, which the legs' stage works on)
  std::vector<glm::dvec3> placed = posed;
  for (int t = 0; t < T; ++t)
    for (int j = 0; j < J; ++j) {
      const glm::dvec3 d(smooth[t].x, 0.0, smooth[t].y);
      m.pos(t, j) += d;
      placed[static_cast<size_t>(t) * J + j] += d;
    }
  if (opt.leg_ik) detail::pin_with_leg_ik(m, s, legs, placed, opt, contact_joint, contact_where, smooth);
  if (!opt.floor) return;
  for (int t = 0; t < T; ++t) {
    double lowest = placed[static_cast<size_t>(t) * J + s.contact_joints[0]].y;
    for (int k = 1; k < nc; ++k) lowest = std::min(lowest, placed[static_cast<size_t>(t) * J + s.contact_joints[k]].y);
    const double lift = std::max(0.0, -lowest);
    for (int j = 0; j < J; ++j) m.pos(t, j).y += lift;
  }
}

}  // namespace skel
}  // namespace bpc
