// Kinematic phase edits through the pipeline (src/part_edits.cpp: bpc::edit_motion, Context::edit_last) with
// the shipped model (data/model): a generated wave edited, the edit's report, locality on the output's joint
// rotations, edit_last's all-or-nothing replacement of last(), and the errors naming the edit. The numeric
// response checks that need a known rhythm use a SYNTHETIC motion on the model's skeleton (the right arm
// swinging at 1 Hz, everything else still): a generated wave's legs always jitter a little, so "does not
// oscillate" is checked on the still legs of the synthetic motion.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <set>
#include <string>
#include <vector>

#include "bpc/phase/response.hpp"
#include "bpc/pipeline.hpp"
#include "bpc/skeleton/features.hpp"
#include "bpc/skeleton/rotation.hpp"
#include "golden.hpp"

using namespace bpc;

namespace {

const Model& shipped() {
  static const Model m = Model::load(test::data_path("model"));
  return m;
}

GenerateParams wave(int frames = 100) {
  GenerateParams p;
  p.text = "a person waves with the right hand";
  p.n_frames = frames;
  p.seed = 0;
  p.sampler = SamplerKind::LCM;
  return p;
}

std::vector<phase::PhaseEdit> edits(std::initializer_list<const char*> e) {
  std::vector<phase::PhaseEdit> v;
  for (const char* s : e) v.push_back(phase::parse_edit(s));
  return v;
}

bool in_right_arm(int j) {
  const auto& arm = shipped().skeleton().part_joints.at("right_up");
  return std::find(arm.begin(), arm.end(), j) != arm.end();
}

// A motion of the model's skeleton standing still, the right arm (UpperArm_R, LowerArm_R) swinging with a
// period of 20 frames (1 Hz at 20 fps) for `frames` feature rows; its swing angles scaled by `gain`.
Motion synthetic_wave(int frames = 100, double gain = 1.0) {
  const Model& model = shipped();
  const skel::Skeleton& s = model.skeleton();
  const int J = s.n_joints();
  skel::Motion m(frames + 1, J, s.fps);
  m.offsets = s.offsets;
  auto aa = [](glm::dvec3 axis, double angle) {
    axis = glm::normalize(axis);
    const double h = std::sin(angle / 2);
    return skel::quat_to_mat(glm::dquat(std::cos(angle / 2), axis.x * h, axis.y * h, axis.z * h));
  };
  const int ua = s.joint_index("UpperArm_R"), la = s.joint_index("LowerArm_R");
  for (int t = 0; t <= frames; ++t) {
    const double ph = 2 * 3.141592653589793 * t / 20.0;
    m.pos(t, 0) = glm::dvec3(0.0, 0.93, 0.0);
    m.rot(t, ua) = aa({0, 0, 1}, -1.1) * aa({0.3, 0.2, 1.0}, gain * 0.5 * std::sin(ph));
    m.rot(t, la) = aa({1, 0, 0}, 0.5) * aa({0.0, 1.0, 0.2}, gain * 0.6 * std::sin(ph + 0.7));
  }
  skel::fk_in_place(m, s);
  Motion out;
  out.features = skel::motion_to_features(m, s);
  out.features_norm = model.normalise(out.features);
  out.fps = s.fps;
  model.kinematics(out);
  return out;
}

}  // namespace

TEST(KinematicEdit, ArmAmplitudeOnAGeneratedWave) {
  const Model& model = shipped();
  const skel::Skeleton& s = model.skeleton();
  Context ctx(model);
  const Motion before = ctx.generate(wave());
  ASSERT_EQ(before.n_frames(), 100);
  std::vector<PartEditReport> rep;
  const Motion after = edit_motion(ctx, before, edits({"right_arm.A*=1.5"}), &rep);
  ASSERT_EQ(after.n_frames(), before.n_frames());
  ASSERT_EQ(after.features.cols(), before.features.cols());
  ASSERT_EQ(rep.size(), 1u);
  EXPECT_EQ(rep[0].edit, "right_arm.A*=1.5");
  EXPECT_EQ(rep[0].applied, 1.5);
  EXPECT_GT(rep[0].part_hz, 0.0);  // the waving arm has a rhythm
  // Joint positions of the part (root-relative std): less than the rotation gain, since the arm's joints also
  // move with the unedited trunk (the shoulder entirely); seeds 0-2 give 1.29-1.34.
  EXPECT_GT(rep[0].model_free, 1.2);
  EXPECT_LT(rep[0].model_free, 1.7);
  EXPECT_TRUE(std::isfinite(rep[0].extractor));  // the shipped model has a phase extractor
  EXPECT_GT(rep[0].extractor, 1.1);
  // locality: every joint outside the right arm keeps its rotation exactly (joint 0 included: heading, tilt)
  const int J = s.n_joints();
  ASSERT_EQ(after.rotations.rows(), before.rotations.rows());
  ASSERT_EQ(after.rotations.cols(), J * 4);
  double arm_change = 0;
  for (int j = 0; j < J; ++j)
    for (int t = 0; t < before.n_frames(); ++t)
      for (int c = 0; c < 4; ++c) {
        const float a = after.rotations(t, 4 * j + c), b = before.rotations(t, 4 * j + c);
        if (in_right_arm(j))
          arm_change = std::max(arm_change, static_cast<double>(std::abs(a - b)));
        else
          ASSERT_EQ(a, b) << s.names[j] << " frame " << t;
      }
  EXPECT_GT(arm_change, 1e-2);
  // the output is consistent: features_norm = normalise(features), positions / rotations filled
  EXPECT_LT((after.features_norm - model.normalise(after.features)).cwiseAbs().maxCoeff(), 1e-6f);
  EXPECT_EQ(after.positions.rows(), after.n_frames());
  EXPECT_EQ(after.fps, before.fps);
}

TEST(KinematicEdit, EditLastReplacesLastOnlyWhenEveryEditSucceeds) {
  const Model& model = shipped();
  Context ctx(model);
  EXPECT_NE(test::error_message([&] { ctx.edit_last(edits({"right_arm.A*=1.5"})); }).find("no motion generated yet"),
            std::string::npos);
  const Motion before = ctx.generate(wave(80));
  const auto e = edits({"right_arm.A*=1.5", "left_arm.F*=0.8"});
  std::vector<PartEditReport> rep_motion, rep_last;
  const Motion expected = edit_motion(ctx, before, e, &rep_motion);
  const Motion& got = ctx.edit_last(e, &rep_last);
  EXPECT_EQ(&got, &ctx.last());
  ASSERT_EQ(got.n_frames(), 80);
  EXPECT_TRUE(got.features == expected.features);
  EXPECT_TRUE(got.rotations == expected.rotations);
  EXPECT_FALSE(got.features == before.features);
  ASSERT_EQ(rep_last.size(), 2u);
  EXPECT_EQ(rep_last[1].edit, "left_arm.F*=0.8");  // PhaseEdit::to_string: 17 digits
  EXPECT_EQ(rep_last[0].model_free, rep_motion[0].model_free);
  // a failing edit list (the second edit is a channel edit) leaves last() as it was, the good first one unapplied
  const Mat kept = ctx.last().features, kept_rot = ctx.last().rotations;
  std::vector<PartEditReport> untouched(3);
  const std::string err = test::error_message([&] { ctx.edit_last(edits({"right_arm.A*=2", "right_arm.A.0*=2"}), &untouched); });
  EXPECT_NE(err.find("edit 'right_arm.A.0*=2'"), std::string::npos) << err;
  EXPECT_TRUE(ctx.last().features == kept);
  EXPECT_TRUE(ctx.last().rotations == kept_rot);
  EXPECT_EQ(untouched.size(), 3u);  // the report is only written on success
  // an empty edit list is the identity
  const Motion same = edit_motion(ctx, ctx.last(), {});
  EXPECT_TRUE(same.features == kept);
}

TEST(KinematicEdit, ErrorsNameTheEdit) {
  const Model& model = shipped();
  Context ctx(model);
  const Motion m = ctx.generate_features(wave(60));
  auto err = [&](const char* e) { return test::error_message([&] { (void)edit_motion(ctx, m, edits({e})); }); };
  std::string e = err("right_arm.A.0*=2");
  EXPECT_NE(e.find("edit 'right_arm.A.0*=2': a kinematic edit moves a whole body part"), std::string::npos) << e;
  EXPECT_NE(e.find("--edit-mode control"), std::string::npos) << e;
  e = err("right_arm.B+=0.1");  // the grammar takes B; the kinematic mode does not
  EXPECT_NE(e.find("edit 'right_arm.B+="), std::string::npos) << e;
  EXPECT_NE(e.find("B edits need the control edit mode"), std::string::npos) << e;
  e = err("right_arm.A*=2@0:500");
  EXPECT_NE(e.find("edit 'right_arm.A*=2@0:500'"), std::string::npos) << e;
  EXPECT_NE(e.find("outside the clip of 60"), std::string::npos) << e;
  e = err("tail.A*=2");
  EXPECT_NE(e.find("edit 'tail.A*=2'"), std::string::npos) << e;
  EXPECT_NE(e.find("unknown body part 'tail'"), std::string::npos) << e;
  // the motion itself
  Motion one = m;
  one.features = m.features.topRows(1);
  e = test::error_message([&] { (void)edit_motion(ctx, one, edits({"right_arm.A*=2"})); });
  EXPECT_NE(e.find("1 frame(s)"), std::string::npos) << e;
  Motion bad = m;
  bad.features(3, 10) = std::nanf("");
  e = test::error_message([&] { (void)edit_motion(ctx, bad, edits({"right_arm.A*=2"})); });
  EXPECT_NE(e.find("NaN or infinity"), std::string::npos) << e;
  Motion narrow = m;
  narrow.features = m.features.leftCols(100);
  e = test::error_message([&] { (void)edit_motion(ctx, narrow, edits({"right_arm.A*=2"})); });
  EXPECT_NE(e.find("feature columns"), std::string::npos) << e;
}

TEST(KinematicEdit, ResponsesOnAKnownRhythm) {
  const Model& model = shipped();
  Context ctx(model);
  const Motion m = synthetic_wave(100);
  ASSERT_EQ(m.n_frames(), 100);
  std::vector<PartEditReport> rep;
  // S: 0.25 cycles of the arm's 1 Hz = 5 frames; the arm's measured lag is 0.25 cycles
  Motion out = edit_motion(ctx, m, edits({"right_arm.S+=0.25"}), &rep);
  ASSERT_EQ(rep.size(), 1u);
  EXPECT_NEAR(rep[0].part_hz, 1.0, 0.05);
  EXPECT_NEAR(rep[0].applied, 5.0, 0.3);
  EXPECT_NEAR(rep[0].model_free, 0.25, 0.03);
  EXPECT_EQ(out.n_frames(), 100);
  // F: the arm's dominant frequency halves
  out = edit_motion(ctx, m, edits({"right_arm.F*=0.5"}), &rep);
  EXPECT_EQ(rep[0].applied, 0.5);
  EXPECT_NEAR(rep[0].model_free, 0.5, 0.05);
  // A: the response is that of the same motion with the swing angles scaled by 1.5 (below 1.5: the joint
  // positions are not linear in angles of this size), and so are the arm's positions
  out = edit_motion(ctx, m, edits({"right_arm.A*=1.5"}), &rep);
  const Motion ref = synthetic_wave(100, 1.5);
  const skel::Skeleton& s = model.skeleton();
  const double expected =
      phase::part_amplitude(skel::features_to_motion(ref.features, s), s, "right_up") /
      phase::part_amplitude(skel::features_to_motion(m.features, s), s, "right_up");
  EXPECT_GT(expected, 1.3);
  EXPECT_NEAR(rep[0].model_free, expected, 1e-3);
  EXPECT_LT((out.rotations - ref.rotations).cwiseAbs().maxCoeff(), 1e-4f);
  // the still legs have no rhythm: a shift in cycles is undefined
  const std::string e = test::error_message([&] { (void)edit_motion(ctx, m, edits({"left_leg.S+=0.25"})); });
  EXPECT_NE(e.find("edit 'left_leg.S+=0.25': 'left_leg' does not oscillate"), std::string::npos) << e;
  // ... but an amplitude edit of a still part is fine and changes nothing
  out = edit_motion(ctx, m, edits({"left_leg.A*=1.5"}), &rep);
  EXPECT_LT((out.features - m.features).cwiseAbs().maxCoeff(), 1e-5f);
}

// A long (windowed) motion: the edit keeps its 2,000 frames and the rotations outside the legs, and its measures
// read a bounded window (an unbounded spectrum over every frame took minutes at the 20,000-frame limit). The
// report's slow-down compares windows holding the same stretch of the walk (frequency_ratio in
// src/part_edits.cpp); with same-rows windows the stretches differed and an exact x0.5 read 0.46-1.10 over
// seeds 1-5 (1.0-1.1 for three). The median over 5 seeds: one seed's walk may turn (its heading frame, which
// the legs' clock does not move, mixes into the feet's trajectories) and read otherwise (1.37 for seed 4).
TEST(KinematicEdit, LongMotionKeepsItsLengthAndTheOtherJoints) {
  const Model& model = shipped();
  const skel::Skeleton& s = model.skeleton();
  Context ctx(model);
  GenerateParams p;
  p.text = "a person walks forward";
  p.n_frames = 2000;
  std::vector<double> hz, ratio;
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    p.seed = seed;
    const Motion before = ctx.generate(p);
    std::vector<PartEditReport> rep;
    const Motion after = edit_motion(ctx, before, edits({"legs.F*=0.5"}), &rep);
    ASSERT_EQ(after.n_frames(), 2000);
    ASSERT_EQ(rep.size(), 1u);
    hz.push_back(rep[0].part_hz);
    ratio.push_back(rep[0].model_free);
    const auto& legs_l = s.part_joints.at("left_low");
    const auto& legs_r = s.part_joints.at("right_low");
    for (int j = 1; j < s.n_joints(); ++j) {
      if (std::count(legs_l.begin(), legs_l.end(), j) || std::count(legs_r.begin(), legs_r.end(), j)) continue;
      for (int t = 0; t < 2000; t += 97)
        for (int c = 0; c < 4; ++c) ASSERT_EQ(after.rotations(t, 4 * j + c), before.rotations(t, 4 * j + c)) << j;
    }
  }
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  EXPECT_GT(median(hz), 0.3);     // the walks step
  EXPECT_NEAR(median(ratio), 0.5, 0.1);  // the steps at half their rate
}
