// Kinematic body-part edits (include/bpc/skeleton/part_edit.hpp: skel::apply_part_edit) on the features of a
// SYNTHETIC motion on the real skeleton (data/skeleton.json): the body walks on a circle (turning heading), the
// legs swing and the right arm waves with a sinusoidal rotation (period 20 frames = 1 Hz) about a fixed axis
// around a non-identity base pose, on UpperArm_R and LowerArm_R (Shoulder_R stays still so that the heading,
// which reads UpperArm_R's position, does not depend on the arm's swing). 81 frames -> 80 feature rows = 4 whole
// cycles, so each animated joint's mean rotation is its base pose exactly.
//
// Expected results are built analytically: the same motion with the arm's angle scaled (A), its clock retimed
// (F) or shifted (S), run through FK and motion_to_features. Tolerances: 2e-5 (rotations, metres) where the edit
// is exact up to float32 features; 1e-2 rad / 1e-2 m where F resamples between frames (slerp of a 1 Hz swing).
#include <gtest/gtest.h>

#include <glm/gtc/quaternion.hpp>

#include <cmath>
#include <complex>
#include <cstring>
#include <algorithm>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "bpc/skeleton/features.hpp"
#include "bpc/skeleton/part_edit.hpp"
#include "bpc/skeleton/rotation.hpp"
#include "bpc/skeleton/skeleton.hpp"
#include "golden.hpp"

using namespace bpc;
using namespace bpc::skel;

namespace {

constexpr double kPi = 3.141592653589793;
constexpr int kFrames = 81;     // motion frames -> 80 feature rows
constexpr double kPeriod = 20;  // frames per cycle of the arm and the legs

const Skeleton& skeleton() {
  static const Skeleton s = Skeleton::load(test::data_path("skeleton.json"));
  return s;
}

glm::dmat3 axis_angle(glm::dvec3 axis, double angle) {
  axis = glm::normalize(axis);
  const double s = std::sin(angle / 2);
  return quat_to_mat(glm::dquat(std::cos(angle / 2), axis.x * s, axis.y * s, axis.z * s));
}

// The right arm's two animated joints: base pose, swing axis, amplitude (rad) and phase (rad).
struct Swing {
  const char* joint;
  glm::dmat3 base;
  glm::dvec3 axis;
  double amp, phase;
};
const std::vector<Swing>& arm_swings() {
  static const std::vector<Swing> v = {
      {"UpperArm_R", axis_angle({0, 0, 1}, -1.1), {0.3, 0.2, 1.0}, 0.5, 0.0},
      {"LowerArm_R", axis_angle({1, 0, 0}, 0.5), {0.0, 1.0, 0.2}, 0.6, 0.7},
  };
  return v;
}
double swing_angle(const Swing& w, double tau) { return w.amp * std::sin(2 * kPi * tau / kPeriod + w.phase); }

struct Synth {
  double arm_gain = 1;                                          // the arm's angles scaled by this
  std::function<double(int)> arm_clock = [](int t) { return double(t); };  // the arm's angle at this time
  bool walk = true;                                             // circle walk with swinging legs; else stand still
  double bob = 0, pitch = 0;  // pelvis bob (m) and forward tilt (rad) amplitudes, at twice the step rate
};

// FK-consistent motion of kFrames frames (see the file comment).
Motion synth(const Synth& o = Synth()) {
  const Skeleton& s = skeleton();
  const int J = s.n_joints();
  Motion m(kFrames, J, s.fps);
  m.offsets = s.offsets;
  const int ul = s.joint_index("UpperLeg_L"), ur = s.joint_index("UpperLeg_R"), ll = s.joint_index("LowerLeg_L"),
            lr = s.joint_index("LowerLeg_R");
  const double omega = 0.01, radius = 4.0;  // heading turns 0.01 rad per frame, 0.04 m per frame forward
  for (int t = 0; t < kFrames; ++t) {
    const double psi = o.walk ? omega * t : 0.0;
    const double beat = std::sin(4 * kPi * t / kPeriod);
    m.pos(t, 0) = o.walk ? glm::dvec3(radius * (1 - std::cos(psi)), 0.93 + o.bob * beat, radius * std::sin(psi))
                         : glm::dvec3(0.2, 0.93, -0.1);
    m.rot(t, 0) = rot_y(psi) * axis_angle({1, 0, 0}, o.pitch * beat);
    for (const Swing& w : arm_swings())
      m.rot(t, s.joint_index(w.joint)) = w.base * axis_angle(w.axis, o.arm_gain * swing_angle(w, o.arm_clock(t)));
    if (o.walk) {
      const double ph = 2 * kPi * t / kPeriod;
      m.rot(t, ul) = axis_angle({1, 0, 0}, 0.4 * std::sin(ph));
      m.rot(t, ur) = axis_angle({1, 0, 0}, -0.4 * std::sin(ph));
      m.rot(t, ll) = axis_angle({1, 0, 0}, 0.3 * (1 + std::sin(ph + 1.0)));
      m.rot(t, lr) = axis_angle({1, 0, 0}, 0.3 * (1 - std::sin(ph + 1.0)));
    }
  }
  fk_in_place(m, s);
  return m;
}
Mat features(const Synth& o = Synth()) { return motion_to_features(synth(o), skeleton()); }

std::vector<int> arm_joints() { return skeleton().part_joints.at("right_up"); }
std::vector<int> leg_joints() {
  std::vector<int> j = skeleton().part_joints.at("left_low");
  for (int x : skeleton().part_joints.at("right_low")) j.push_back(x);
  return j;
}
bool is_descendant_or_self(int j, const std::vector<int>& of) {
  for (int k = j; k >= 0; k = skeleton().parents[k])
    for (int a : of)
      if (k == a) return true;
  return false;
}

// Signed swing angle of joint `w` in the features (rotation relative to its base, about its axis).
std::vector<double> angles(const Mat& f, const Swing& w) {
  const Skeleton& s = skeleton();
  const int J = s.n_joints(), j = s.joint_index(w.joint);
  const std::vector<glm::dmat3> rot = features_to_local_rotations(f, s);
  std::vector<double> a(static_cast<size_t>(f.rows()));
  const glm::dvec3 axis = glm::normalize(w.axis);
  for (int t = 0; t < f.rows(); ++t) {
    glm::dquat q = mat_to_quat(glm::transpose(w.base) * rot[static_cast<size_t>(t) * J + j]);
    if (q.w < 0) q = glm::dquat(-q.w, -q.x, -q.y, -q.z);
    a[static_cast<size_t>(t)] = 2 * std::atan2(glm::dot(glm::dvec3(q.x, q.y, q.z), axis), q.w);
  }
  return a;
}

// DFT bin (1 .. N/2) of largest power of a signal with its mean removed.
int dominant_bin(const std::vector<double>& x) {
  const int N = static_cast<int>(x.size());
  double mean = 0;
  for (double v : x) mean += v / N;
  int best = 1;
  double best_p = -1;
  for (int k = 1; k <= N / 2; ++k) {
    std::complex<double> acc(0, 0);
    for (int t = 0; t < N; ++t) acc += (x[static_cast<size_t>(t)] - mean) * std::polar(1.0, -2 * kPi * k * t / N);
    if (std::norm(acc) > best_p) best_p = std::norm(acc), best = k;
  }
  return best;
}

// Max |a - b| over rows [r0, r1) and the columns of group `g` belonging to joints selected by `pick`
// (per-joint groups: ric and rot6d skip joint 0, local_vel includes it).
double max_diff(const Mat& a, const Mat& b, const std::string& g, int r0, int r1,
                const std::function<bool(int)>& pick) {
  const Skeleton& s = skeleton();
  const FeatureSlice& sl = s.layout.at(g);
  const int per = g == "rot6d" ? 6 : 3, first = g == "local_vel" ? 0 : 1;
  double e = 0;
  for (int j = first; j < s.n_joints(); ++j) {
    if (!pick(j)) continue;
    for (int c = sl.start + per * (j - first); c < sl.start + per * (j - first + 1); ++c)
      for (int t = r0; t < r1; ++t) e = std::max(e, static_cast<double>(std::abs(a(t, c) - b(t, c))));
  }
  return e;
}
bool bit_identical_cols(const Mat& a, const Mat& b, int c0, int c1) {
  for (int t = 0; t < a.rows(); ++t)
    for (int c = c0; c < c1; ++c)
      if (std::memcmp(&a(t, c), &b(t, c), sizeof(float)) != 0) return false;
  return true;
}
// Every column of the joints outside `edited` and their descendants (ric, rot6d, local_vel) and the root
// channels and foot contacts: bit for bit the same.
void expect_untouched_outside(const Mat& in, const Mat& out, const std::vector<int>& edited, bool root_too = true) {
  const Skeleton& s = skeleton();
  for (int j = 0; j < s.n_joints(); ++j) {
    if (is_descendant_or_self(j, edited)) continue;
    if (j > 0) {
      const int r6 = s.layout.at("rot6d").start + 6 * (j - 1), ric = s.layout.at("ric").start + 3 * (j - 1);
      EXPECT_TRUE(bit_identical_cols(in, out, r6, r6 + 6)) << "rot6d of " << s.names[j];
      EXPECT_TRUE(bit_identical_cols(in, out, ric, ric + 3)) << "ric of " << s.names[j];
    }
    const int v = s.layout.at("local_vel").start + 3 * j;
    EXPECT_TRUE(bit_identical_cols(in, out, v, v + 3)) << "local_vel of " << s.names[j];
  }
  if (root_too) {
    for (const char* g : {"root_rot_vel", "root_lin_vel_xz", "root_height", "root_rot6d", "foot_contact"})
      EXPECT_TRUE(bit_identical_cols(in, out, s.layout.at(g).start, s.layout.at(g).end)) << g;
  }
}

PartEdit edit_of(std::vector<int> joints, char kind, double value) {
  PartEdit e;
  e.joints = std::move(joints);
  e.kind = kind;
  e.value = value;
  e.period = kPeriod;
  return e;
}
PartEdit arm_edit(char kind, double value) { return edit_of(arm_joints(), kind, value); }

}  // namespace

TEST(PartEdit, SyntheticMotionIsWhatTheTestsAssume) {
  const Mat f = features();
  ASSERT_EQ(f.rows(), kFrames - 1);
  ASSERT_EQ(f.cols(), skeleton().feature_dim());
  for (const Swing& w : arm_swings()) {
    const std::vector<double> a = angles(f, w);
    for (int t = 0; t < f.rows(); ++t) EXPECT_NEAR(a[static_cast<size_t>(t)], swing_angle(w, t), 2e-5) << w.joint << " " << t;
    EXPECT_EQ(dominant_bin(a), 4);  // 4 cycles in 80 rows
  }
  // the walk: 0.04 m per frame forward in the heading frame
  const int lv = skeleton().layout.at("root_lin_vel_xz").start;
  for (int t = 0; t < f.rows(); ++t) EXPECT_NEAR(std::hypot(f(t, lv), f(t, lv + 1)), 0.04, 1e-4);
}

TEST(PartEdit, AmplitudeScalesTheArmsDeviationFromItsMeanAndNothingElse) {
  const Mat in = features();
  const Mat out = apply_part_edit(in, skeleton(), arm_edit('A', 1.5));
  ASSERT_EQ(out.rows(), in.rows());
  ASSERT_EQ(out.cols(), in.cols());
  for (const Swing& w : arm_swings()) {
    const std::vector<double> a = angles(out, w);
    for (int t = 0; t < out.rows(); ++t)
      EXPECT_NEAR(a[static_cast<size_t>(t)], 1.5 * swing_angle(w, t), 2e-5) << w.joint << " frame " << t;
  }
  expect_untouched_outside(in, out, arm_joints());
  // the arm's positions and velocities: those of the same motion with the swing scaled, through FK
  Synth o;
  o.arm_gain = 1.5;
  const Mat ref = features(o);
  auto arm = [&](int j) { return is_descendant_or_self(j, arm_joints()); };
  EXPECT_LT(max_diff(out, ref, "rot6d", 0, out.rows(), arm), 2e-5);
  EXPECT_LT(max_diff(out, ref, "ric", 0, out.rows(), arm), 2e-5);
  EXPECT_LT(max_diff(out, ref, "local_vel", 0, out.rows() - 1, arm), 2e-5);  // the last row's is extrapolated
  EXPECT_GT(max_diff(out, in, "ric", 0, out.rows(), arm), 0.05);  // and the hand really moved
}

TEST(PartEdit, AmplitudeOneIsTheIdentityAndZeroFreezesTheMeanPose) {
  const Mat in = features();
  const Mat same = apply_part_edit(in, skeleton(), arm_edit('A', 1.0));
  EXPECT_LT((same - in).cwiseAbs().maxCoeff(), 1e-5f);
  const Mat frozen = apply_part_edit(in, skeleton(), arm_edit('A', 0.0));
  for (const Swing& w : arm_swings())
    for (double a : angles(frozen, w)) EXPECT_NEAR(a, 0.0, 2e-5) << w.joint;
  expect_untouched_outside(in, frozen, arm_joints());
}

TEST(PartEdit, AmplitudeFollowsTheFrameWeights) {
  const Mat in = features();
  PartEdit e = arm_edit('A', 1.5);
  e.weight.assign(static_cast<size_t>(in.rows()), 0.0);
  for (int t = 40; t < in.rows(); ++t) e.weight[static_cast<size_t>(t)] = 1.0;
  const Mat out = apply_part_edit(in, skeleton(), e);
  for (const Swing& w : arm_swings()) {
    const std::vector<double> a = angles(out, w);
    for (int t = 0; t < out.rows(); ++t)
      EXPECT_NEAR(a[static_cast<size_t>(t)], (t < 40 ? 1.0 : 1.5) * swing_angle(w, t), 2e-5) << w.joint << " " << t;
  }
  expect_untouched_outside(in, out, arm_joints());
}

// F x rate on the arm: its angles follow the retimed clock (beyond the clip: whole 20-frame periods back), the
// 4 cycles of the clip become 4 * rate, nothing else moves, and the arm's positions match the retimed motion.
static void expect_arm_retimed(double rate, int cycles) {
  const Mat in = features();
  const Mat out = apply_part_edit(in, skeleton(), arm_edit('F', rate));
  ASSERT_EQ(out.rows(), in.rows());
  for (const Swing& w : arm_swings()) {
    const std::vector<double> a = angles(out, w);
    for (int t = 0; t < out.rows(); ++t)
      EXPECT_NEAR(a[static_cast<size_t>(t)], swing_angle(w, rate * t), 1e-2) << w.joint << " frame " << t;
    EXPECT_EQ(dominant_bin(a), cycles) << w.joint;
  }
  expect_untouched_outside(in, out, arm_joints());
  Synth o;
  o.arm_clock = [rate](int t) { return rate * t; };
  auto arm = [&](int j) { return is_descendant_or_self(j, arm_joints()); };
  EXPECT_LT(max_diff(out, features(o), "ric", 0, out.rows(), arm), 1e-2);
}

TEST(PartEdit, FrequencyHalvedSlowsTheArmsClock) { expect_arm_retimed(0.5, 2); }

// the clock runs to 1.5 * 79 = 118.5 > 79: continued with whole cycles of the arm's period
TEST(PartEdit, FrequencyRaisedContinuesTheCyclePeriodically) { expect_arm_retimed(1.5, 6); }

TEST(PartEdit, FrequencyWithoutPeriodHoldsTheEnd) {
  const Mat in = features();
  PartEdit e = arm_edit('F', 1.5);
  e.period = 0;
  const Mat out = apply_part_edit(in, skeleton(), e);
  ASSERT_EQ(out.rows(), in.rows());
  const int last = static_cast<int>(in.rows()) - 1;
  for (const Swing& w : arm_swings()) {
    const std::vector<double> a = angles(out, w);
    for (int t = 0; t < out.rows(); ++t)
      EXPECT_NEAR(a[static_cast<size_t>(t)], swing_angle(w, std::min(1.5 * t, double(last))), 1e-2) << t;
  }
}

TEST(PartEdit, ShiftShowsWhatTheArmDidKFramesLater) {
  const Mat in = features();
  auto arm = [&](int j) { return is_descendant_or_self(j, arm_joints()); };
  for (int k : {5, -3}) {
    const Mat out = apply_part_edit(in, skeleton(), arm_edit('S', k));
    ASSERT_EQ(out.rows(), in.rows());
    for (const Swing& w : arm_swings()) {
      const std::vector<double> a_in = angles(in, w), a = angles(out, w);
      for (int t = 0; t < out.rows(); ++t) {
        const int src = t + k;
        if (src >= 0 && src < in.rows()) {  // inside the clip: the same rotation as at t + k
          EXPECT_NEAR(a[static_cast<size_t>(t)], a_in[static_cast<size_t>(src)], 1e-6) << k << " " << t;
        }
        EXPECT_NEAR(a[static_cast<size_t>(t)], swing_angle(w, t + k), 2e-5) << k << " " << t;  // periodic beyond
      }
    }
    expect_untouched_outside(in, out, arm_joints());
    Synth o;
    o.arm_clock = [k](int t) { return double(t + k); };
    const Mat ref = features(o);
    EXPECT_LT(max_diff(out, ref, "ric", 0, out.rows(), arm), 2e-5) << k;
    EXPECT_LT(max_diff(out, ref, "local_vel", 0, out.rows() - 1, arm), 2e-5) << k;
  }
}

TEST(PartEdit, LegsWithTheRootRetimedHalveTheWalkingSpeed) {
  const Skeleton& s = skeleton();
  const Mat in = features();
  PartEdit e = edit_of(leg_joints(), 'F', 0.5);
  e.root_follows = true;
  const Mat out = apply_part_edit(in, s, e);
  ASSERT_EQ(out.rows(), in.rows());
  const int lv = s.layout.at("root_lin_vel_xz").start;
  double speed_in = 0, speed_out = 0;
  for (int t = 0; t < in.rows(); ++t) {
    speed_in += std::hypot(in(t, lv), in(t, lv + 1)) / in.rows();
    speed_out += std::hypot(out(t, lv), out(t, lv + 1)) / in.rows();
  }
  EXPECT_NEAR(speed_out / speed_in, 0.5, 1e-3);
  // the legs' swing runs at half the rate
  const int ul = s.joint_index("UpperLeg_L");
  const std::vector<glm::dmat3> rot = features_to_local_rotations(out, s);
  std::vector<double> swing(static_cast<size_t>(out.rows()));
  for (int t = 0; t < out.rows(); ++t) {
    glm::dquat q = mat_to_quat(rot[static_cast<size_t>(t) * s.n_joints() + ul]);
    swing[static_cast<size_t>(t)] = 2 * std::atan2(q.x, q.w);
    EXPECT_NEAR(swing[static_cast<size_t>(t)], 0.4 * std::sin(2 * kPi * 0.5 * t / kPeriod), 1e-2) << t;
  }
  EXPECT_EQ(dominant_bin(swing), 2);
  // the upper body keeps its rotations and root-relative positions; it travels with the root (slower)
  const int head = s.joint_index("Head"), vel = s.layout.at("local_vel").start;
  for (int j = 1; j < s.n_joints(); ++j) {
    if (is_descendant_or_self(j, e.joints)) continue;
    const int r6 = s.layout.at("rot6d").start + 6 * (j - 1), ric = s.layout.at("ric").start + 3 * (j - 1);
    EXPECT_TRUE(bit_identical_cols(in, out, r6, r6 + 6)) << s.names[j];
    EXPECT_TRUE(bit_identical_cols(in, out, ric, ric + 3)) << s.names[j];
  }
  for (int t = 0; t < out.rows(); ++t) {  // + the root's velocity change (heading frame), x and z
    EXPECT_NEAR(out(t, vel + 3 * head + 0), in(t, vel + 3 * head + 0) - 0.5 * in(t, lv), 1e-6) << t;
    EXPECT_NEAR(out(t, vel + 3 * head + 1), in(t, vel + 3 * head + 1), 1e-6) << t;
    EXPECT_NEAR(out(t, vel + 3 * head + 2), in(t, vel + 3 * head + 2) - 0.5 * in(t, lv + 1), 1e-6) << t;
  }
  // heading and height untouched (the legs do not include the pelvis)
  for (const char* g : {"root_rot_vel", "root_height", "root_rot6d"})
    EXPECT_TRUE(bit_identical_cols(in, out, s.layout.at(g).start, s.layout.at(g).end)) << g;
}

TEST(PartEdit, LegsWithoutRootFollowKeepTheRootsTravel) {
  const Skeleton& s = skeleton();
  const Mat in = features();
  const PartEdit e = edit_of(leg_joints(), 'F', 0.5);
  const Mat out = apply_part_edit(in, s, e);
  expect_untouched_outside(in, out, e.joints, false);
  for (const char* g : {"root_rot_vel", "root_lin_vel_xz", "root_height", "root_rot6d"})
    EXPECT_TRUE(bit_identical_cols(in, out, s.layout.at(g).start, s.layout.at(g).end)) << g;
}

TEST(PartEdit, TrunkAmplitudeScalesThePelvisTiltAndBobButNotTheHeading) {
  const Skeleton& s = skeleton();
  Synth o;
  o.bob = 0.02;
  o.pitch = 0.1;
  const Mat in = features(o);
  PartEdit e;
  e.joints = s.part_joints.at("trunk");
  e.kind = 'A';
  e.value = 1.5;
  const Mat out = apply_part_edit(in, s, e);
  ASSERT_EQ(out.rows(), in.rows());
  const int h = s.layout.at("root_height").start, r0 = s.layout.at("root_rot6d").start;
  double mean = 0;
  for (int t = 0; t < in.rows(); ++t) mean += in(t, h) / in.rows();
  for (int t = 0; t < in.rows(); ++t) {
    EXPECT_NEAR(out(t, h) - mean, 1.5 * (in(t, h) - mean), 1e-6) << t;
    // the tilt in the heading frame: a pitch about x of 1.5 times the original (the mean tilt is ~0)
    const glm::dmat3 ti = rot6d_to_mat(in.data() + static_cast<Eigen::Index>(t) * in.cols() + r0),
                     to = rot6d_to_mat(out.data() + static_cast<Eigen::Index>(t) * out.cols() + r0);
    EXPECT_NEAR(std::atan2(at(to, 2, 1), at(to, 1, 1)), 1.5 * std::atan2(at(ti, 2, 1), at(ti, 1, 1)), 2e-4) << t;
  }
  for (const char* g : {"root_rot_vel", "root_lin_vel_xz"})
    EXPECT_TRUE(bit_identical_cols(in, out, s.layout.at(g).start, s.layout.at(g).end)) << g;
  for (int j = 1; j < s.n_joints(); ++j) {
    if (std::find(e.joints.begin(), e.joints.end(), j) != e.joints.end()) continue;
    const int r6 = s.layout.at("rot6d").start + 6 * (j - 1);
    EXPECT_TRUE(bit_identical_cols(in, out, r6, r6 + 6)) << "rot6d of " << s.names[j];
  }
  // the heading is the features' (never re-derived): the same motion without the trunk edit reads back the same
  std::vector<double> psi_in, psi_out;
  std::vector<glm::dvec3> root_in, root_out;
  recover_root(in, s, psi_in, root_in);
  recover_root(out, s, psi_out, root_out);
  for (int t = 0; t < in.rows(); ++t) EXPECT_EQ(psi_in[static_cast<size_t>(t)], psi_out[static_cast<size_t>(t)]);
}

TEST(PartEdit, WholeBodyShiftRetimesEveryRow) {
  const Skeleton& s = skeleton();
  const Mat in = features();
  PartEdit e;
  for (int j = 0; j < s.n_joints(); ++j) e.joints.push_back(j);
  e.kind = 'S';
  e.value = 3;
  e.period = 0;  // held at the end
  const Mat out = apply_part_edit(in, s, e);
  ASSERT_EQ(out.rows(), in.rows());
  const int last = static_cast<int>(in.rows()) - 1;
  for (int t = 0; t < out.rows(); ++t) {
    const int src = std::min(t + 3, last);
    for (int c = 0; c < in.cols(); ++c) ASSERT_EQ(out(t, c), in(src, c)) << "row " << t << " col " << c;
  }
  e.kind = 'F';
  e.value = 0.5;
  const Mat slow = apply_part_edit(in, s, e);
  const int lv = s.layout.at("root_lin_vel_xz").start, rv = s.layout.at("root_rot_vel").start;
  for (int t = 0; t < out.rows(); ++t) {
    EXPECT_NEAR(std::hypot(slow(t, lv), slow(t, lv + 1)), 0.02, 1e-4) << t;  // velocities scaled by the rate
    EXPECT_NEAR(slow(t, rv), 0.5 * in(t, rv), 1e-6) << t;
  }
}

// Against the Python reference (bpc_ref.part_edit, golden pipeline_part_edit): a synthetic periodic walk edited
// in A, F and S on arms, legs with the root following, the trunk with the pelvis, frame ramps, periodic
// continuation and held ends, the whole body; every feature within 1e-4 (scaled).
TEST(PartEdit, MatchesPython) {
  const Skeleton& s = skeleton();
  const test::Golden g("pipeline_part_edit");
  const Mat in = g.in("features");
  const std::vector<double> ramp = g.z.at("in.ramp").values<double>();
  int cases = 0;
  for (const std::string& key : g.z.names()) {
    if (key.rfind("in.params.", 0) != 0) continue;
    const std::string name = key.substr(std::strlen("in.params."));
    SCOPED_TRACE(name);
    const std::vector<double> prm = g.z.at(key).values<double>();
    PartEdit e;
    for (std::int64_t j : g.z.at("in.joints." + name).values<std::int64_t>()) e.joints.push_back(static_cast<int>(j));
    e.kind = static_cast<char>(prm[0]);
    e.value = prm[1];
    if (prm[2] != 0) e.weight = ramp;
    e.root_follows = prm[3] != 0;
    e.period = prm[4];
    test::expect_close(apply_part_edit(in, s, e), g, name, 1e-4);
    ++cases;
  }
  EXPECT_EQ(cases, 8);
}

TEST(PartEdit, BadEditsThrow) {
  const Skeleton& s = skeleton();
  const Mat in = features();
  auto msg = [&](const PartEdit& e, const Mat& f) { return test::error_message([&] { (void)apply_part_edit(f, s, e); }); };
  PartEdit e = arm_edit('A', 1.5);
  e.weight.assign(10, 1.0);
  EXPECT_NE(msg(e, in).find("10 frame weights for a motion of 80 frames"), std::string::npos) << msg(e, in);
  e = arm_edit('B', 0.1);
  EXPECT_NE(msg(e, in).find("unknown kind 'B'"), std::string::npos) << msg(e, in);
  e = arm_edit('A', -1.5);
  EXPECT_NE(msg(e, in).find("negative"), std::string::npos) << msg(e, in);
  e = arm_edit('F', -0.5);
  EXPECT_NE(msg(e, in).find("negative"), std::string::npos) << msg(e, in);
  EXPECT_EQ(msg(arm_edit('S', -4), in), "");  // a negative shift is fine
  e = arm_edit('A', std::numeric_limits<double>::quiet_NaN());
  EXPECT_NE(msg(e, in).find("non-finite"), std::string::npos) << msg(e, in);
  e = arm_edit('S', std::numeric_limits<double>::infinity());
  EXPECT_NE(msg(e, in).find("non-finite"), std::string::npos) << msg(e, in);
  for (int j : {21, -1}) {
    e = arm_edit('A', 1.5);
    e.joints.push_back(j);
    EXPECT_NE(msg(e, in).find("joint " + std::to_string(j) + " outside the skeleton's 21 joints"), std::string::npos)
        << msg(e, in);
  }
  e = arm_edit('A', 1.5);
  e.joints.clear();
  EXPECT_NE(msg(e, in).find("no joints"), std::string::npos) << msg(e, in);
  const Mat one = in.topRows(1);
  EXPECT_NE(msg(arm_edit('A', 1.5), one).find("1 frame(s), an edit needs at least 2"), std::string::npos)
      << msg(arm_edit('A', 1.5), one);
  const Mat narrow = in.leftCols(100);
  EXPECT_NE(msg(arm_edit('A', 1.5), narrow), "");
}
