// Response measures (bpc/phase/response.hpp) on synthetic motions: a T-pose whose right hand swings up and
// down sinusoidally (0.2 m, 0.5 Hz, 120 frames at 20 fps = 3 whole cycles) and whose left hand swings
// slightly sideways; edits scale, speed up or shift the right hand's swing. Exact expectations: the std of
// a whole number of sine cycles is amp / sqrt 2, untouched parts change by exactly 0. The spectral peak and
// the lag are interpolated, hence the small tolerances there. Closed-loop measures run on synthetic
// PhaseParams edited with apply_edits.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "bpc/phase/edits.hpp"
#include "bpc/phase/response.hpp"
#include "golden.hpp"

using namespace bpc;
using namespace bpc::phase;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

namespace {

constexpr double kPi = 3.141592653589793;

const skel::Skeleton& skeleton() {
  static const skel::Skeleton s = skel::Skeleton::load(test::data_path("skeleton.json"));
  return s;
}

struct Swing {
  double amp = 0.2;    // metres
  double hz = 0.5;     // cycles per second
  double ahead = 0.0;  // cycles the swing runs ahead
};

// The swinging T-pose; `speed` (m/s) walks the root forward and `yaw_rate` (rad/s) turns the whole body.
skel::Motion swinging(const Swing& right, int T = 120, double speed = 0, double yaw_rate = 0) {
  const skel::Skeleton& s = skeleton();
  const int J = s.n_joints();
  const glm::dvec3 root0(0, 0.9, 0);
  const std::vector<glm::dvec3> rest =
      skel::fk(s.parents, {root0}, std::vector<glm::dmat3>(J, glm::dmat3(1.0)), s.offsets);
  skel::Motion m(T, J, 20);
  const int hand = s.joint_index("Hand_R"), lhand = s.joint_index("Hand_L");
  for (int t = 0; t < T; ++t) {
    const double sec = t / m.fps;
    const glm::dvec3 root(0.1 * sec * speed, 0.9, speed * sec);
    const glm::dmat3 yaw = skel::rot_y(yaw_rate * sec);
    for (int j = 0; j < J; ++j) {
      glm::dvec3 local = rest[j] - root0;
      if (j == hand) local.y += right.amp * std::sin(2 * kPi * (right.hz * sec + right.ahead));
      if (j == lhand) local.x += 0.05 * std::sin(2 * kPi * 0.8 * sec);
      m.pos(t, j) = root + yaw * local;
    }
  }
  return m;
}

// Phase parameters of a steady rhythm: A = 1 (channel 0) and 0.5 (channel 1), S advancing at `hz`.
PhaseParams rhythm(int T = 60, double hz = 1.0) {
  PhaseParams p(T, 5, 2);
  for (int t = 0; t < T; ++t)
    for (int c = 0; c < 10; ++c) {
      p.A(t, c) = c % 2 ? 0.5f : 1.0f;
      p.F(t, c) = static_cast<float>(hz);
      p.S(t, c) = static_cast<float>(hz * t / 20.0 + 0.1 * c);
    }
  return p;
}

PhaseParams edited(const PhaseParams& p, const std::string& edit) {
  return apply_edits(p, {parse_edit(edit)}, false);
}

// gmock matcher: the callable throws a bpc::Error whose message contains `text`.
auto throws(const char* text) { return ThrowsMessage<Error>(HasSubstr(text)); }

int part_index(const std::string& name) { return skeleton().body_parts().resolve(name)[0]; }

}  // namespace

TEST(Response, EndEffectorsAndPartJoints) {
  const skel::Skeleton& s = skeleton();
  EXPECT_EQ(s.names[end_effector(s, "right_arm")], "Hand_R");
  EXPECT_EQ(s.names[end_effector(s, "left_low")], "Foot_L");
  EXPECT_EQ(s.names[end_effector(s, "trunk")], "Head");
  EXPECT_EQ(part_joints(s, "legs").size(), 8u);
  EXPECT_THAT([&] { end_effector(s, "arms"); }, throws("names 2 body parts"));
}

TEST(Response, AmplitudeIsTheSwingStdAndScales) {
  const skel::Skeleton& s = skeleton();
  const skel::Motion base = swinging({}), wide = swinging({0.3, 0.5, 0});
  EXPECT_NEAR(part_amplitude(base, s, "right_arm"), 0.2 / std::sqrt(2.0), 1e-9);  // only the hand moves
  EXPECT_NEAR(part_amplitude(wide, s, "right_arm") / part_amplitude(base, s, "right_arm"), 1.5, 1e-9);
  EXPECT_NEAR(part_amplitude(base, s, "left_leg"), 0.0, 1e-12);
}

TEST(Response, RootRelativeHeadingFrameIgnoresWalkingAndTurning) {
  const skel::Skeleton& s = skeleton();
  const skel::Motion still = swinging({}), walking = swinging({}, 120, 1.2, 0.4);
  EXPECT_NEAR(part_amplitude(walking, s, "right_arm"), part_amplitude(still, s, "right_arm"), 1e-9);
  EXPECT_NEAR(part_amplitude(walking, s, "left_leg"), 0.0, 1e-9);
  EXPECT_NEAR(dominant_frequency(walking, s, "right_arm"), dominant_frequency(still, s, "right_arm"), 1e-9);
  for (double c : part_changes(walking, still, s)) EXPECT_NEAR(c, 0.0, 1e-9);
}

TEST(Response, DominantFrequencyAndItsRatio) {
  const skel::Skeleton& s = skeleton();
  const skel::Motion base = swinging({}), fast = swinging({0.2, 1.0, 0});
  EXPECT_NEAR(dominant_frequency(base, s, "right_arm"), 0.5, 0.01);
  EXPECT_NEAR(dominant_frequency(base, s, "left_arm"), 0.8, 0.01);
  EXPECT_NEAR(dominant_frequency(fast, s, "right_arm") / dominant_frequency(base, s, "right_arm"), 2.0, 0.03);
  EXPECT_TRUE(std::isnan(dominant_frequency(base, s, "left_leg")));  // motionless
  // below f_min there is no peak to find for a signal of 0.1 Hz only
  std::vector<double> slow(120);
  for (int t = 0; t < 120; ++t) slow[t] = std::sin(2 * kPi * 0.1 * t / 20.0);
  EXPECT_GE(dominant_frequency(slow, 20.0), kResponseMinHz);
}

TEST(Response, LagOfAQuarterPeriodShift) {
  const skel::Skeleton& s = skeleton();
  const skel::Motion base = swinging({});
  EXPECT_NEAR(response_lag(swinging({0.2, 0.5, 0.25}), base, s, "right_arm"), 0.25, 0.02);
  EXPECT_NEAR(response_lag(swinging({0.2, 0.5, -0.25}), base, s, "right_arm"), -0.25, 0.02);
  EXPECT_NEAR(response_lag(swinging({0.2, 0.5, 0.1}), base, s, "right_arm"), 0.1, 0.02);
  EXPECT_NEAR(response_lag(swinging({0.3, 0.5, 0}), base, s, "right_arm"), 0.0, 1e-3);  // scaling does not shift
  EXPECT_TRUE(std::isnan(response_lag(base, base, s, "left_leg")));
}

TEST(Response, ClosedLoopAmplitudeRateAndShift) {
  const PhaseParams p = rhythm();
  const int r = part_index("right_arm"), l = part_index("left_arm");
  EXPECT_EQ(strongest_channel(p, r), 0);
  EXPECT_NEAR(mean_amplitude(p, r), 0.75, 1e-9);
  EXPECT_NEAR(mean_amplitude(edited(p, "right_arm.A*=1.5"), r) / mean_amplitude(p, r), 1.5, 1e-6);
  EXPECT_NEAR(phase_advance_rate(p, r, 0, 20.0), 1.0, 1e-5);
  EXPECT_NEAR(phase_advance_rate(edited(p, "right_arm.F*=0.5"), r, 0, 20.0), 0.5, 1e-5);
  EXPECT_NEAR(phase_advance_rate(edited(p, "right_arm.F*=0.5"), l, 0, 20.0), 1.0, 1e-5);
  EXPECT_NEAR(mean_shift(edited(p, "right_arm.S+=0.25"), p, r), 0.25, 1e-5);
  EXPECT_NEAR(mean_shift(edited(p, "right_arm.S+=0.45"), p, r), 0.45, 1e-5);   // circular: no cancelling
  EXPECT_NEAR(mean_shift(edited(p, "right_arm.S+=-0.45"), p, r), -0.45, 1e-5);
  EXPECT_NEAR(mean_shift(edited(p, "right_arm.S+=0.7"), p, r), -0.3, 1e-5);    // wrapped
  EXPECT_NEAR(mean_shift(edited(p, "right_arm.S+=0.25"), p, l), 0.0, 1e-6);
}

TEST(Response, MeasureResponseOfAnAmplitudeEditIsLocal) {
  const skel::Skeleton& s = skeleton();
  const PhaseParams p = rhythm(120, 0.5);
  const PhaseParams cmd = edited(p, "right_arm.A*=1.5");
  const int r = part_index("right_arm");
  const std::vector<PartResponse> rows = measure_response(swinging({}), swinging({0.3, 0.5, 0}), p, cmd, cmd, s, {r});
  ASSERT_EQ(rows.size(), 5u);
  for (const PartResponse& row : rows) {
    SCOPED_TRACE(row.part);
    EXPECT_EQ(row.edited, row.part == "right_up");
    if (row.edited) {
      EXPECT_NEAR(row.a_commanded, 1.5, 1e-6);
      EXPECT_NEAR(row.a_realized, 1.5, 1e-6);
      EXPECT_NEAR(row.amplitude_ratio, 1.5, 1e-9);
      EXPECT_NEAR(row.frequency_ratio, 1.0, 1e-9);
      EXPECT_NEAR(row.lag, 0.0, 1e-3);
      EXPECT_NEAR(row.change, 0.1 / std::sqrt(2.0) / 2.0, 1e-9);  // one of 4 joints moves by 0.1 sin
      EXPECT_TRUE(std::isnan(row.locality));
    } else {
      EXPECT_NEAR(row.a_commanded, 1.0, 1e-9);
      EXPECT_NEAR(row.change, 0.0, 1e-12);
      EXPECT_NEAR(row.locality, 0.0, 1e-12);
    }
    EXPECT_NEAR(row.rate_commanded, 1.0, 1e-5);
    EXPECT_NEAR(row.shift_commanded, 0.0, 1e-6);
  }
  // a non-edited part that moves: locality = its change / the edited part's change
  skel::Motion both = swinging({0.3, 0.5, 0});
  const int lhand = s.joint_index("Hand_L");
  for (int t = 0; t < both.n_frames; ++t) both.pos(t, lhand).y += 0.1 * std::sin(2 * kPi * 0.5 * t / 20.0);
  const std::vector<PartResponse> rows2 = measure_response(swinging({}), both, p, cmd, cmd, s, {r});
  EXPECT_NEAR(rows2[part_index("left_arm")].locality, 1.0, 1e-9);
}

TEST(Response, Errors) {
  const skel::Skeleton& s = skeleton();
  const skel::Motion base = swinging({});
  EXPECT_THAT([&] { part_changes(swinging({}, 100), base, s); },
              throws("the edited motion has 100 frames, the unedited one 120"));
  EXPECT_THAT([&] { response_lag(swinging({}, 60), base, s, "right_arm"); }, throws("frames"));
  EXPECT_THAT([&] { part_amplitude(swinging({}, 3), s, "right_arm"); }, throws("need at least 4"));
  EXPECT_THAT([&] { part_amplitude(base, s, "tail"); }, throws("unknown body part 'tail'"));
  skel::Motion few(120, 5, 20);
  EXPECT_THAT([&] { part_amplitude(few, s, "right_arm"); }, throws("5 joints"));
  EXPECT_THAT([&] { positions_motion(Mat::Zero(10, 7), 20); }, throws("[T, J * 3]"));
  EXPECT_THAT([&] { dominant_frequency(std::vector<double>(3, 0.0), 20); }, throws("need at least"));
  const PhaseParams p = rhythm();
  EXPECT_THAT([&] { mean_shift(rhythm(50), p, 0); }, throws("different shapes"));
  EXPECT_THAT([&] { mean_amplitude(p, 7); }, throws("part index 7"));
  EXPECT_THAT([&] { measure_response(base, base, p, p, rhythm(50), s, {1}); }, throws("different shapes"));
  EXPECT_THAT([&] { measure_response(base, base, p, p, p, s, {9}); }, throws("edited part index 9"));
}

TEST(Response, PositionsMotionReadsBpcMotionPositions) {
  Mat pos(4, 6);
  for (int i = 0; i < 24; ++i) pos.data()[i] = static_cast<float>(i);
  const skel::Motion m = positions_motion(pos, 20);
  EXPECT_EQ(m.n_frames, 4);
  EXPECT_EQ(m.n_joints, 2);
  EXPECT_EQ(m.pos(2, 1), glm::dvec3(pos(2, 3), pos(2, 4), pos(2, 5)));
}
