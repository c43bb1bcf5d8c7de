// Skeleton tests: skeleton.json loading, features -> positions / rotations, BVH -> motion -> features against
// tools/bpc_ref/features.py on a SYNTHETIC Bandai-hierarchy BVH (golden case pipeline_skeleton), the BVH writer
// round trip, bad BVH inputs, the JSON output and the foot lock (against tools/bpc_ref/foot_lock.py: golden case
// pipeline_foot_lock).
// Tolerances (|err| / (1 + |ref|)): float64 paths 1e-9; float32 features 1e-6; round trip features -> BVH ->
// features 2e-5 (6-decimal text, float32 features, re-integrated root); the foot lock 1e-6 absolute (float32
// references).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <ctime>
#include <cstdio>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <sstream>

#include "bpc/core/npz.hpp"
#include "bpc/skeleton/all.hpp"
#include "golden.hpp"

using namespace bpc;
using namespace bpc::skel;

namespace {

const Skeleton& skeleton() {
  static const Skeleton s = Skeleton::load(test::data_path("skeleton.json"));
  return s;
}
const NpzFile& gold() {
  static const NpzFile z = NpzFile::load(test::data_path("golden/pipeline_skeleton.npz"));
  return z;
}
std::string synthetic_path() { return test::data_path("golden/pipeline_synthetic.bvh"); }
std::string synthetic_text() {
  std::ifstream f(synthetic_path());
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}
Mat mat2(const NpyArray& a) {
  std::vector<float> v = a.values<float>();
  return ConstMatMap(v.data(), a.shape[0], a.shape[1]);
}
double err_pos(const std::vector<glm::dvec3>& got, const NpyArray& ref) {
  std::vector<double> r = ref.values<double>();
  EXPECT_EQ(r.size(), got.size() * 3);
  double e = 0;
  for (size_t i = 0; i < got.size() && 3 * i + 2 < r.size(); ++i)
    for (int a = 0; a < 3; ++a) e = std::max(e, std::abs(got[i][a] - r[3 * i + a]) / (1 + std::abs(r[3 * i + a])));
  return e;
}
double err_rot(const std::vector<glm::dmat3>& got, const NpyArray& ref) {  // ref [..., 3, 3] row-major
  std::vector<double> r = ref.values<double>();
  EXPECT_EQ(r.size(), got.size() * 9);
  double e = 0;
  for (size_t i = 0; i < got.size() && 9 * i + 8 < r.size(); ++i)
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) e = std::max(e, std::abs(at(got[i], a, b) - r[9 * i + 3 * a + b]));
  return e;
}
double err_mat(const Mat& got, const Mat& ref) {
  EXPECT_EQ(got.rows(), ref.rows());
  EXPECT_EQ(got.cols(), ref.cols());
  if (got.rows() != ref.rows() || got.cols() != ref.cols()) return 1e9;
  return ((got - ref).array().abs() / (1 + ref.array().abs())).maxCoeff();
}
std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}
std::vector<std::string> split_lines(const std::string& s) {
  std::vector<std::string> v;
  std::istringstream is(s);
  std::string l;
  while (std::getline(is, l)) v.push_back(l);
  return v;
}
std::string join_lines(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& l : v) s += l + "\n";
  return s;
}
int first_frame_line(const std::vector<std::string>& v) {  // 0-based index of the first motion line
  for (size_t i = 0; i < v.size(); ++i)
    if (v[i].rfind("Frame Time:", 0) == 0) return static_cast<int>(i) + 1;
  return -1;
}

}  // namespace

TEST(Skeleton, LoadsTheSharedDefinition) {
  const Skeleton& s = skeleton();
  EXPECT_EQ(s.n_joints(), 21);
  EXPECT_EQ(s.names[0], "Hips");
  EXPECT_EQ(s.parents[0], -1);
  EXPECT_EQ(s.feature_dim(), 257);
  EXPECT_EQ(s.fps, 20);
  EXPECT_EQ(s.layout.at("ric").size(), 60);
  EXPECT_EQ(s.layout.at("local_vel").start, 184);
  EXPECT_EQ(s.contact_joints.size(), 4u);
  EXPECT_EQ(s.bvh_source_root, "joint_Root");
  // bpc_ref.phase.part_feature_indices: local_vel of each part's joints
  std::vector<int> idx = s.part_feature_indices("right_up");
  ASSERT_EQ(idx.size(), 12u);
  EXPECT_EQ(idx[0], 184 + 3 * s.joint_index("Shoulder_R"));
  // the body parts of the JSON are the phase module's
  phase::BodyParts bp = s.body_parts();
  EXPECT_EQ(bp.parts(), phase::BodyParts::standard().parts());
  EXPECT_EQ(bp.known_names(), phase::BodyParts::standard().known_names());
  EXPECT_NE(error_of([&] { s.layout.at("velocity"); }).find("known: root_rot_vel"), std::string::npos);
}

TEST(Skeleton, MissingKeysAndBadValuesAreClearErrors) {
  std::ifstream f(test::data_path("skeleton.json"));
  const nlohmann::json full = nlohmann::json::parse(f);
  for (const char* key : {"joints", "parents", "offsets", "feature_groups", "feature_dim", "foot_contact",
                          "bvh_bind_rotations", "body_parts", "version"}) {
    nlohmann::json d = full;
    d.erase(key);
    const std::string msg = error_of([&] { Skeleton::from_json(d, "sk.json"); });
    EXPECT_NE(msg.find(std::string("sk.json': missing key '") + key + "'"), std::string::npos) << msg;
  }
  nlohmann::json d = full;
  d["fps"] = "twenty";
  EXPECT_NE(error_of([&] { Skeleton::from_json(d, "sk.json"); }).find("bad value of 'fps'"), std::string::npos);
  d = full;
  d["parents"][3] = 7;
  EXPECT_NE(error_of([&] { Skeleton::from_json(d, "sk.json"); }).find("parents must come first"), std::string::npos);
  d = full;
  d["feature_dim"] = 263;
  EXPECT_NE(error_of([&] { Skeleton::from_json(d, "sk.json"); }).find("feature_dim 263"), std::string::npos);
  EXPECT_NE(error_of([] { Skeleton::load("/nonexistent/skeleton.json"); }).find("cannot open"), std::string::npos);
  EXPECT_NE(error_of([] { Skeleton::parse("{ not json", "x.json"); }).find("x.json': bad JSON"), std::string::npos);
}

TEST(Rotation, HelpersAreConsistent) {
  const double ang[3] = {30.0, -20.0, 75.0};
  glm::dmat3 r = euler_to_matrix(ang, "ZXY");
  auto e = matrix_to_euler_zxy(r);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(e[i], ang[i], 1e-9);
  glm::dmat3 r2 = quat_to_mat(mat_to_quat(r));
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) EXPECT_NEAR(at(r, a, b), at(r2, a, b), 1e-12);
  auto d6 = mat_to_6d(r);
  glm::dmat3 r3 = rot6d_to_mat(d6.data());
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) EXPECT_NEAR(at(r, a, b), at(r3, a, b), 1e-12);
  glm::dvec3 z = rot_y(0.5) * glm::dvec3(0, 0, 1);
  EXPECT_NEAR(z.x, std::sin(0.5), 1e-15);
}

// BVH -> motion -> features on the synthetic file: the same numbers as features.load_bvh_motion +
// motion_to_features (30 fps -> 20 fps resampling, joint_Root folding, median offsets, canonicalisation).
TEST(Skeleton, BvhToFeaturesMatchesPython) {
  const Skeleton& s = skeleton();
  Motion m = read_bvh_motion(synthetic_path(), s);
  EXPECT_EQ(m.n_frames, 20);
  const double ep = err_pos(m.positions, gold().at("motion.positions"));
  const double er = err_rot(m.rotations, gold().at("motion.rotations"));
  const double eo = err_pos(m.offsets, gold().at("motion.offsets"));
  std::printf("[ golden ] bvh motion: positions %.3g rotations %.3g offsets %.3g\n", ep, er, eo);
  EXPECT_LE(ep, 1e-9);
  EXPECT_LE(er, 1e-9);
  EXPECT_LE(eo, 1e-9);
  const Mat F = bvh_to_features(synthetic_path(), s);
  const double ef = err_mat(F, mat2(gold().at("features")));
  std::printf("[ golden ] bvh features: %.3g\n", ef);
  EXPECT_LE(ef, 1e-6);
  const double eraw = err_mat(motion_to_features(m, s, false), mat2(gold().at("features_raw")));
  EXPECT_LE(eraw, 1e-6);
}

// features -> joint positions (recover_from_ric) and local rotations (6D Gram-Schmidt), on clean features and
// on noisy ones (non-orthonormal 6D).
TEST(Skeleton, FeaturesToPositionsAndRotationsMatchPython) {
  const Skeleton& s = skeleton();
  for (const char* k : {"clean", "noisy"}) {
    const Mat f = mat2(gold().at(std::string("in.") + k));
    const double ep = err_pos(recover_from_ric(f, s), gold().at(std::string("positions.") + k));
    const double er = err_rot(features_to_local_rotations(f, s), gold().at(std::string("rotations.") + k));
    std::printf("[ golden ] features -> positions (%s) %.3g, rotations %.3g\n", k, ep, er);
    EXPECT_LE(ep, 1e-9);
    EXPECT_LE(er, 1e-9);
  }
  const Mat f = mat2(gold().at("in.clean"));
  std::vector<bool> c = foot_contacts(f, s);
  ASSERT_EQ(c.size(), static_cast<size_t>(f.rows()) * 4);
  for (Eigen::Index t = 0; t < f.rows(); ++t)
    for (int k = 0; k < 4; ++k) EXPECT_EQ(c[t * 4 + k], f(t, s.layout.at("foot_contact").start + k) > 0.5f);
  EXPECT_THROW(recover_from_ric(Mat::Zero(3, 100), s), Error);
}

// features -> BVH -> read -> features: close to the input (the last row is lost: velocities need frame t+1).
TEST(Skeleton, BvhRoundTrip) {
  const Skeleton& s = skeleton();
  const Mat F = mat2(gold().at("features"));
  Motion m = features_to_motion(F, s);
  for (bool six : {false, true}) {
    BvhWriteOptions opt;
    opt.all_position_channels = six;
    const std::string text = motion_to_bvh(m, s, opt);
    EXPECT_NE(text.find("Frame Time: 0.05\n"), std::string::npos);
    EXPECT_NE(text.find("ROOT joint_Root"), std::string::npos);
    Bvh b = parse_bvh(text, "roundtrip.bvh");
    EXPECT_EQ(b.n_frames, m.n_frames);
    EXPECT_EQ(b.n_channels, six ? 22 * 6 : 6 + 6 + 20 * 3);
    Motion m2 = bvh_to_motion(b, s);
    ASSERT_EQ(m2.n_frames, m.n_frames);
    const Mat F2 = motion_to_features(m2, s);
    const double e = err_mat(F2, F.topRows(F.rows() - 1));
    std::printf("[ golden ] round trip features -> BVH (%d channels) -> features: %.3g\n", six ? 6 : 3, e);
    EXPECT_LE(e, 2e-5);
    double ep = 0;  // the rotations survive the text
    for (size_t i = 0; i < m.rotations.size(); ++i)
      for (int a = 0; a < 3; ++a)
        for (int c = 0; c < 3; ++c) ep = std::max(ep, std::abs(at(m.rotations[i], a, c) - at(m2.rotations[i], a, c)));
    EXPECT_LE(ep, 1e-6);
  }
  // write_bvh to a file and read it back
  const std::string path = ::testing::TempDir() + "bpc_roundtrip.bvh";
  write_bvh(path, m, s);
  EXPECT_EQ(read_bvh_motion(path, s).n_frames, m.n_frames);
  std::remove(path.c_str());
  EXPECT_THROW(write_bvh("/nonexistent/dir/x.bvh", m, s), Error);
}

TEST(Skeleton, BvhResamplesToModelFps) {
  const Skeleton& s = skeleton();
  Motion m = features_to_motion(mat2(gold().at("features")), s);  // 19 frames
  std::string text = motion_to_bvh(m, s);
  const size_t p = text.find("Frame Time: 0.05");
  text.replace(p, 16, "Frame Time: 0.025");  // now 40 fps: 18 intervals = 0.45 s -> 10 frames at 20 fps
  Motion r = bvh_to_motion(parse_bvh(text, "fast.bvh"), s);
  EXPECT_EQ(r.n_frames, 10);
  EXPECT_EQ(r.fps, 20);
  // frame k of the result is frame 2k of the file
  for (int k = 0; k < 10; ++k) EXPECT_NEAR(glm::length(r.pos(k, 5) - m.pos(2 * k, 5)), 0.0, 0.05);
}

TEST(Skeleton, BadBvhInputsNameFileAndLine) {
  const Skeleton& s = skeleton();
  const std::string good = synthetic_text();
  const std::vector<std::string> L = split_lines(good);
  const int f0 = first_frame_line(L);
  ASSERT_GT(f0, 0);
  auto parse_err = [&](const std::string& text) { return error_of([&] { bvh_to_motion(parse_bvh(text, "bad.bvh"), s); }); };
  auto expect_msg = [&](const std::string& msg, const std::string& a, const std::string& b) {
    EXPECT_NE(msg.find(a), std::string::npos) << msg;
    EXPECT_NE(msg.find(b), std::string::npos) << msg;
  };
  auto replace_line = [&](int i, const std::string& l) {
    std::vector<std::string> v = L;
    v[i] = l;
    return join_lines(v);
  };
  EXPECT_EQ(parse_err(good), "");
  // unknown joint name
  {
    std::string t = good;
    t.replace(t.find("JOINT Spine"), 11, "JOINT Spline");
    expect_msg(parse_err(t), "bad.bvh:10: unknown joint 'Spline'", "Hips, Spine");
  }
  // wrong parent (Neck and Head swapped)
  {
    std::string t = good;
    t.replace(t.find("JOINT Neck"), 10, "JOINT XXXX");
    t.replace(t.find("JOINT Head"), 10, "JOINT Neck");
    t.replace(t.find("JOINT XXXX"), 10, "JOINT Head");
    expect_msg(parse_err(t), "bad.bvh:", "has parent");
  }
  // wrong channel count on a frame line
  {
    std::string l = L[f0 + 2];
    l = l.substr(0, l.rfind(' '));
    expect_msg(parse_err(replace_line(f0 + 2, l)), "bad.bvh:" + std::to_string(f0 + 3) + ": expected 132 values, got 131", "");
  }
  // non-numeric token, NaN, inf
  for (const char* tok : {"abc", "nan", "inf", "1.0.0", "--1"}) {
    std::string l = L[f0 + 4];
    l = l.substr(0, l.rfind(' ')) + " " + tok;
    expect_msg(parse_err(replace_line(f0 + 4, l)), "bad.bvh:" + std::to_string(f0 + 5) + ":", tok);
  }
  // zero frames, absurd frame times, missing frames, extra frames
  expect_msg(parse_err(replace_line(f0 - 2, "Frames: 0")), "bad.bvh:" + std::to_string(f0 - 1) + ": the file has zero frames", "");
  expect_msg(parse_err(replace_line(f0 - 1, "Frame Time: 0")), "absurd frame time", std::to_string(f0) + ":");
  expect_msg(parse_err(replace_line(f0 - 1, "Frame Time: 5")), "absurd frame time", "");
  expect_msg(parse_err(replace_line(f0 - 1, "Frame Time: x")), "bad frame time", "");
  expect_msg(parse_err(replace_line(f0 - 2, "Frames: 40")), "bad.bvh: header says 40 frames but only 31", "");
  expect_msg(parse_err(replace_line(f0 - 2, "Frames: 30")), "more motion lines", "");
  // hierarchy errors
  expect_msg(parse_err("HIERARCHY\nROOT a\n{\n  OFFSET 0 0\n}\nMOTION\nFrames: 1\nFrame Time: 0.05\n\n"), "bad.bvh:4: OFFSET needs 3 numbers", "");
  expect_msg(parse_err("HIERARCHY\nROOT a\n{\n  CHANNELS 2 Xposition\n}\n"), "bad.bvh:4: CHANNELS declares 2 channels but lists 1", "");
  expect_msg(parse_err("HIERARCHY\nROOT a\n{\n  CHANNELS 1 Wrotation\n}\n"), "unknown channel 'Wrotation'", "");
  expect_msg(parse_err("HIERARCHY\nROOT a\n{\n}\n}\n"), "bad.bvh:5: unbalanced '}'", "");
  expect_msg(parse_err("HIERARCHY\nROOT a\n{\n"), "bad.bvh: no MOTION section", "");
  expect_msg(parse_err("MOTION\n"), "bad.bvh:1: expected HIERARCHY", "");
  expect_msg(parse_err("HIERARCHY\nROOT a\n{\n  FOO 1\n}\n"), "bad.bvh:4: unexpected token", "");
  // missing joint: drop the last leaf (Toes_R, last in the writer's depth-first order) and its 3 values
  {
    Motion m = features_to_motion(mat2(gold().at("features")), s);
    std::vector<std::string> v = split_lines(motion_to_bvh(m, s));
    std::vector<std::string> out;
    bool skipping = false;
    int depth = 0;
    for (size_t i = 0; i < v.size(); ++i) {
      if (v[i].find("JOINT Toes_R") != std::string::npos) {
        skipping = true;
        depth = 0;
        continue;
      }
      if (skipping) {
        if (v[i].find('{') != std::string::npos) ++depth;
        if (v[i].find('}') != std::string::npos && --depth == 0) skipping = false;
        continue;
      }
      out.push_back(v[i]);
    }
    const int g0 = first_frame_line(out);
    for (size_t i = g0; i < out.size(); ++i)
      for (int k = 0; k < 3; ++k) out[i] = out[i].substr(0, out[i].rfind(' '));
    expect_msg(parse_err(join_lines(out)), "bad.bvh: missing joints of the Bandai skeleton: Toes_R", "");
  }
  // a single frame parses but cannot become a motion
  {
    std::vector<std::string> v(L.begin(), L.begin() + f0 + 1);
    v[f0 - 2] = "Frames: 1";
    expect_msg(parse_err(join_lines(v)), "bad.bvh: only 1 frames", "");
  }
  expect_msg(error_of([] { read_bvh("/nonexistent/x.bvh"); }), "BVH file: cannot open file '/nonexistent/x.bvh': not found", "");
}

TEST(Skeleton, JsonOutput) {
  const Skeleton& s = skeleton();
  Motion m = features_to_motion(mat2(gold().at("features")), s);
  nlohmann::json j = motion_to_json(m, s);
  EXPECT_EQ(j["format"], "bpc-motion");
  EXPECT_EQ(j["fps"], 20.0);
  EXPECT_EQ(j["n_frames"], m.n_frames);
  EXPECT_EQ(j["joints"].size(), 21u);
  EXPECT_EQ(j["joints"][0], "Hips");
  ASSERT_EQ(j["positions"].size(), static_cast<size_t>(m.n_frames));
  ASSERT_EQ(j["positions"][3].size(), 21u);
  EXPECT_DOUBLE_EQ(j["positions"][3][7][1].get<double>(), m.pos(3, 7).y);
  const auto& q = j["rotations"][5][9];
  glm::dquat qq(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(), q[3].get<double>());
  EXPECT_NEAR(qq.w * qq.w + qq.x * qq.x + qq.y * qq.y + qq.z * qq.z, 1.0, 1e-12);
  glm::dmat3 r = quat_to_mat(qq);
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) EXPECT_NEAR(at(r, a, b), at(m.rot(5, 9), a, b), 1e-9);
  nlohmann::json back = nlohmann::json::parse(motion_to_json_string(m, s));
  EXPECT_EQ(back["parents"], j["parents"]);
  Motion bad = m;
  bad.positions.pop_back();
  EXPECT_THROW(motion_to_json(bad, s), Error);
}

// ---- foot lock (skeleton/foot_lock.hpp) ---------------------------------------------------------------------
namespace {
// A standing motion whose whole body glides +2 cm per frame in x; the left foot (Foot_L, Toes_L) is flagged in
// contact on frames [0, 15), the right foot on [10, 30).
Motion gliding_motion(const Skeleton& s, int T, std::vector<bool>& contacts) {
  Motion m(T, s.n_joints(), s.fps);
  m.offsets = s.offsets;
  std::vector<glm::dvec3> root(T);
  for (int t = 0; t < T; ++t) root[t] = glm::dvec3(0.02 * t, 0.9, 0.0);
  m.positions = fk(s.parents, root, m.rotations, m.offsets);
  double lowest = 1e9;
  for (int k : s.contact_joints) lowest = std::min(lowest, m.pos(0, k).y);
  for (auto& p : m.positions) p.y -= lowest - 0.01;  // feet 1 cm above the floor
  contacts.assign(static_cast<size_t>(T) * 4, false);
  for (int t = 0; t < T; ++t) {
    contacts[t * 4 + 0] = contacts[t * 4 + 1] = t < 15;
    contacts[t * 4 + 2] = contacts[t * 4 + 3] = t >= 10;
  }
  return m;
}
}  // namespace

TEST(FootLock, PinsContactFeetAndMovesTheWholeBodyRigidly) {
  const Skeleton& s = skeleton();
  std::vector<bool> contacts;
  Motion m = gliding_motion(s, 30, contacts);
  const Motion before = m;
  FootLockOptions root_only;  // stage 1 alone (the legs' IK: the tests below)
  root_only.leg_ik = false;
  foot_lock(m, s, contacts, root_only);
  const int foot_l = s.contact_joints[0];
  // away from the smoothing window's edges the planted left foot stays where it was at frame 0 ...
  for (int t = 3; t < 12; ++t) EXPECT_NEAR(m.pos(t, foot_l).x, before.pos(0, foot_l).x, 1e-9) << "frame " << t;
  // the right foot lands at frame 10 without moving the body and stays there while the left one lifts
  const int foot_r = s.contact_joints[2];
  for (int t = 12; t < 28; ++t) EXPECT_NEAR(m.pos(t, foot_r).x, m.pos(10, foot_r).x, 1e-9) << "frame " << t;
  EXPECT_NEAR(m.pos(10, foot_r).x, before.pos(0, foot_r).x, 1e-9);
  // ... and every joint of a frame moved by the same offset (rotations and bone lengths untouched)
  for (int t = 0; t < 30; ++t) {
    const glm::dvec3 d = m.pos(t, 0) - before.pos(t, 0);
    EXPECT_NEAR(d.y, 0.0, 1e-12);
    for (int j = 1; j < s.n_joints(); ++j) EXPECT_NEAR(glm::length(m.pos(t, j) - before.pos(t, j) - d), 0.0, 1e-12);
  }
  // without contacts nothing moves; with the feet flagged but high above the floor nothing moves either
  Motion free = before;
  foot_lock(free, s, std::vector<bool>(contacts.size(), false));
  EXPECT_EQ(free.positions, before.positions);
  EXPECT_EQ(free.rotations, before.rotations);
  Motion high = before;
  for (auto& p : high.positions) p.y += 0.5;
  const Motion high_before = high;
  foot_lock(high, s, contacts);
  EXPECT_EQ(high.positions, high_before.positions);
  EXPECT_EQ(high.rotations, high_before.rotations);
  EXPECT_THROW(foot_lock(m, s, std::vector<bool>(7, true)), Error);
  FootLockOptions bad;
  bad.release_frames = -1;
  EXPECT_NE(error_of([&] { foot_lock(m, s, contacts, bad); }).find("foot_lock: bad options"), std::string::npos);
  bad = FootLockOptions();
  bad.max_ik_shift = std::nan("");
  EXPECT_THROW(foot_lock(m, s, contacts, bad), Error);
  // a skeleton whose leg is not a hip-knee-ankle chain (a hand hanging from the left knee): the legs' IK refuses
  // it before anything changes, so the motion is left as it was
  Skeleton odd = s;
  odd.parents[odd.joint_index("Hand_R")] = s.parents[s.contact_joints[0]];
  Motion untouched = before;
  EXPECT_NE(error_of([&] { foot_lock(untouched, odd, contacts); }).find("hangs from the leg above the ankle"),
            std::string::npos);
  EXPECT_EQ(untouched.positions, before.positions);
  EXPECT_EQ(untouched.rotations, before.rotations);
  Motion wrong_joints = before;
  wrong_joints.n_joints -= 1;
  EXPECT_NE(error_of([&] { foot_lock(wrong_joints, s, contacts); }).find("joints, the skeleton"), std::string::npos);
}

namespace {
// Joint `joint` of `m` per frame as its rotations pose it from its root positions (what BVH and glTF show).
std::vector<glm::dvec3> posed_joint(const Motion& m, const Skeleton& s, int joint) {
  const std::vector<glm::dvec3> p = fk_positions(m, s);
  std::vector<glm::dvec3> out;
  for (int t = 0; t < m.n_frames; ++t) out.push_back(p[static_cast<size_t>(t) * s.n_joints() + joint]);
  return out;
}
}  // namespace

TEST(FootLock, PinsTheFeetTheRotationsPose) {
  // A generated motion's feature positions and its rotations disagree a little; the BVH shows the rotations.
  // Here the feature positions of the feet stand still while the body (and so the posed feet) glides: the lock
  // must pin the posed feet.
  const Skeleton& s = skeleton();
  std::vector<bool> contacts;
  Motion m = gliding_motion(s, 30, contacts);
  for (int k : s.contact_joints)
    for (int t = 0; t < 30; ++t) m.pos(t, k).x = m.pos(0, k).x;
  foot_lock(m, s, contacts);
  const std::vector<glm::dvec3> foot_l = posed_joint(m, s, s.contact_joints[0]);
  // (frames 0-1: the smoothing of the correction at the motion's start)
  for (int t = 3; t < 12; ++t) EXPECT_NEAR(foot_l[t].x, foot_l[2].x, 1e-9) << "frame " << t;
  EXPECT_LT(m.pos(20, 0).x, 0.02 * 20 - 0.1);  // the root was held back
}

TEST(FootLock, TheFootPlantedFirstHoldsTheBody) {
  // The right leg swings forward relative to the hips while both feet are flagged (frames 10-14): the left
  // foot, planted since frame 0, keeps the body where it is (it does not slide by half the disagreement), and
  // when it lifts the right foot stays where it stood.
  const Skeleton& s = skeleton();
  std::vector<bool> contacts;
  Motion m = gliding_motion(s, 30, contacts);
  const int upper_r = s.joint_index("UpperLeg_R");
  for (int t = 0; t < 30; ++t) {
    const double a = 0.02 * t;  // radians about x: the right foot moves along z relative to the hips
    m.rot(t, upper_r) = glm::dmat3(1, 0, 0, 0, std::cos(a), std::sin(a), 0, -std::sin(a), std::cos(a));
  }
  fk_in_place(m, s);
  foot_lock(m, s, contacts);
  const std::vector<glm::dvec3> foot_l = posed_joint(m, s, s.contact_joints[0]);
  const std::vector<glm::dvec3> foot_r = posed_joint(m, s, s.contact_joints[2]);
  // (to 10 um near the hand-over, frame 15: stage 1's +-2 frame smoothing leaves a residual there that the
  // legs' IK takes up, and these straight legs can only swing, not lengthen)
  for (int t = 3; t < 14; ++t) {
    EXPECT_NEAR(foot_l[t].x, foot_l[2].x, 1e-5) << "frame " << t;
    EXPECT_NEAR(foot_l[t].z, foot_l[2].z, 1e-5) << "frame " << t;
  }
  for (int t = 17; t < 28; ++t) {  // to 0.1 mm: the smoothing of a correction that follows a swing's curve
    EXPECT_NEAR(foot_r[t].x, foot_r[16].x, 1e-4) << "frame " << t;
    EXPECT_NEAR(foot_r[t].z, foot_r[16].z, 1e-4) << "frame " << t;
  }
  EXPECT_LT(glm::length(foot_r[15] - foot_r[14]), 0.01);  // the hand-over does not make the foot jump
}

namespace {
// gliding_motion with bent knees and a root that jerks back and forth (+-1 cm every other frame) as it glides:
// stage 1's smoothing cannot follow the jerk, so only the legs' IK can hold a foot exactly.
Motion jerky_bent_motion(const Skeleton& s, int T, std::vector<bool>& contacts) {
  Motion m = gliding_motion(s, T, contacts);
  for (const char* side : {"_L", "_R"}) {
    const int hip = s.joint_index(std::string("UpperLeg") + side), knee = s.joint_index(std::string("LowerLeg") + side),
              ankle = s.joint_index(std::string("Foot") + side);
    for (int t = 0; t < T; ++t) {
      m.rot(t, hip) = axis_rotation('X', -0.35);  // the thigh forward, the shin back: a knee bent by 0.7 rad
      m.rot(t, knee) = axis_rotation('X', 0.7);
      m.rot(t, ankle) = axis_rotation('X', -0.35);
    }
  }
  for (int t = 0; t < T; ++t) m.pos(t, 0).x += (t % 2 ? 0.01 : -0.01);
  fk_in_place(m, s);
  return m;
}

std::vector<glm::dmat3> global_rotations(const Motion& m, const Skeleton& s, int t) {
  std::vector<glm::dmat3> g(s.n_joints());
  for (int j = 0; j < s.n_joints(); ++j) g[j] = s.parents[j] < 0 ? m.rot(t, j) : g[s.parents[j]] * m.rot(t, j);
  return g;
}
}  // namespace

// jerky_bent_motion locked with the root's stage alone and with both stages (the default options).
struct LockedBothWays {
  std::vector<bool> contacts;
  Motion input, root_only, with_ik;
  FootLockOptions root_only_options, ik;
  explicit LockedBothWays(const Skeleton& s) {
    input = jerky_bent_motion(s, 30, contacts);
    root_only = with_ik = input;
    root_only_options.leg_ik = false;
    foot_lock(root_only, s, contacts, root_only_options);
    foot_lock(with_ik, s, contacts, ik);
  }
};

TEST(FootLock, LegIkHoldsAFootTheRootCannot) {
  const Skeleton& s = skeleton();
  const LockedBothWays l(s);
  const Motion &root_only = l.root_only, &with_ik = l.with_ik;
  const int foot_l = s.contact_joints[0];
  const std::vector<glm::dvec3> a = posed_joint(root_only, s, foot_l), b = posed_joint(with_ik, s, foot_l);
  double slide_root_only = 0.0;
  for (int t = 1; t < 15; ++t) {  // the left foot's contact: [0, 15)
    slide_root_only = std::max(slide_root_only, glm::length(glm::dvec2(a[t].x - a[0].x, a[t].z - a[0].z)));
    EXPECT_NEAR(b[t].x, b[0].x, 1e-9) << "frame " << t;
    EXPECT_NEAR(b[t].z, b[0].z, 1e-9) << "frame " << t;
    EXPECT_NEAR(b[t].y, a[t].y, 1e-9) << "frame " << t;  // its height is not changed
  }
  EXPECT_GT(slide_root_only, 0.005);  // the root alone leaves the foot sliding with the jerk
  const int foot_r = s.contact_joints[2];
  const std::vector<glm::dvec3> r = posed_joint(with_ik, s, foot_r);
  for (int t = 11; t < 30; ++t) EXPECT_NEAR(glm::length(r[t] - r[10]), 0.0, 1e-9) << "frame " << t;
  // only the legs' hip, knee and ankle rotations change; the feet keep their global orientation, the root and
  // the upper body are where stage 1 put them
  std::vector<int> legs;
  for (const char* n : {"UpperLeg_L", "LowerLeg_L", "Foot_L", "UpperLeg_R", "LowerLeg_R", "Foot_R"})
    legs.push_back(s.joint_index(n));
  bool some_leg_turned = false;
  for (int t = 0; t < 30; ++t) {
    const auto ga = global_rotations(root_only, s, t), gb = global_rotations(with_ik, s, t);
    for (int j = 0; j < s.n_joints(); ++j) {
      const bool leg = std::find(legs.begin(), legs.end(), j) != legs.end();
      const double d = glm::length(glm::dvec3(gb[j][0] - ga[j][0])) + glm::length(glm::dvec3(gb[j][1] - ga[j][1])) +
                       glm::length(glm::dvec3(gb[j][2] - ga[j][2]));
      if (leg) some_leg_turned |= d > 1e-6;
      const bool keeps_global = !leg || j == s.joint_index("Foot_L") || j == s.joint_index("Foot_R");
      if (keeps_global) {
        EXPECT_LT(d, 1e-9) << s.names[j] << " frame " << t;
      }
    }
    EXPECT_EQ(with_ik.pos(t, 0), root_only.pos(t, 0));
    for (int j = 0; j < s.n_joints(); ++j) {  // the orthonormal rotations of a skeleton: bone lengths kept
      const glm::dmat3 q = glm::transpose(with_ik.rot(t, j)) * with_ik.rot(t, j);
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(glm::length(q[c] - glm::dmat3(1.0)[c]), 0.0, 1e-9);
    }
  }
  EXPECT_TRUE(some_leg_turned);
  // m.positions (the JSON's) move with the posed legs: the left foot's stays at its frame-0 place too
  for (int t = 1; t < 15; ++t) EXPECT_NEAR(with_ik.pos(t, foot_l).x, with_ik.pos(0, foot_l).x, 1e-9) << "frame " << t;
}

TEST(FootLock, LegIkLeavesALegWithoutAReachableRange) {
  // The legs' IK of one frame (detail::two_bone_ik) asked to move the right ankle by 5 cm: a normal leg turns; a
  // leg whose shin is 2e-7 m has no range of hip-ankle distances to solve in (the bones nearly cancel) and is left
  // exactly as it was, where std::clamp would have been called with lo > hi.
  const Skeleton& s = skeleton();
  std::vector<bool> contacts;
  bpc::skel::detail::LegChain legs[2];
  bpc::skel::detail::leg_chains(s, legs);
  const bpc::skel::detail::LegChain& g = legs[1];
  for (double shin : {-1.0, 2e-7}) {  // -1: the skeleton's own shin
    Motion m = jerky_bent_motion(s, 2, contacts);
    if (shin > 0) m.offsets[g.ankle] = glm::normalize(m.offsets[g.ankle]) * shin;
    fk_in_place(m, s);
    const Motion before = m;
    std::vector<glm::dvec3> pos(s.n_joints());
    std::vector<glm::dmat3> glob = global_rotations(m, s, 0);
    for (int j = 0; j < s.n_joints(); ++j) pos[j] = m.pos(0, j);
    bpc::skel::detail::two_bone_ik(m, 0, g.below_hip, g.hip, g.knee, g.ankle, glob[s.parents[g.hip]], glob[0] * glm::dvec3(0, 0, 1),
                        pos[g.ankle] + glm::dvec3(0.05, 0.0, 0.0), pos, glob);
    const bool turned = m.rot(0, g.hip) != before.rot(0, g.hip) || m.rot(0, g.knee) != before.rot(0, g.knee);
    EXPECT_EQ(turned, shin < 0) << "shin " << shin;
    for (const glm::dvec3& p : pos) EXPECT_TRUE(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z));
  }
}

TEST(FootLock, ALiftedFootFadesBackWithoutAPop) {
  const Skeleton& s = skeleton();
  const LockedBothWays l(s);
  const Motion &input = l.input, &root_only = l.root_only, &with_ik = l.with_ik;
  const FootLockOptions &opt = l.root_only_options, &ik = l.ik;
  std::vector<bool> contacts = l.contacts;
  const int foot_l = s.contact_joints[0];
  const std::vector<glm::dvec3> a = posed_joint(root_only, s, foot_l), b = posed_joint(with_ik, s, foot_l);
  // the left foot lifts at frame 15: what IK moved it by shrinks over release_frames, then it is the root-only foot
  double prev = glm::length(b[14] - a[14]);
  for (int t = 15; t <= 15 + ik.release_frames; ++t) {
    const double shift = glm::length(b[t] - a[t]);
    EXPECT_LE(shift, prev + 1e-12) << "frame " << t;
    prev = shift;
  }
  for (int t = 15 + ik.release_frames; t < 30; ++t) EXPECT_NEAR(glm::length(b[t] - a[t]), 0.0, 1e-9) << "frame " << t;
  // a pin the legs cannot reach is let go: the root jumps 1 m under a planted foot
  Motion jump = input;
  for (int t = 8; t < 30; ++t)
    for (int j = 0; j < s.n_joints(); ++j) jump.pos(t, j).z += 1.0;
  Motion jumped = jump, jumped_root_only = jump;
  foot_lock(jumped, s, contacts);  // stage 1 smooths the jump over +-2 frames: the legs would have to take ~0.5 m
  foot_lock(jumped_root_only, s, contacts, opt);
  const std::vector<glm::dvec3> ja = posed_joint(jumped_root_only, s, foot_l), jb = posed_joint(jumped, s, foot_l);
  double largest = 0.0;
  for (int t = 0; t < 30; ++t) {
    EXPECT_TRUE(std::isfinite(jb[t].x + jb[t].y + jb[t].z));
    largest = std::max(largest, glm::length(jb[t] - ja[t]));
  }
  EXPECT_LE(largest, ik.max_ik_shift + 1e-9);
  // ... and fades back to where the motion puts it before it is pinned again (not held stretched at the limit)
  double smallest_after_jump = 1e9;
  for (int t = 8; t < 15; ++t) smallest_after_jump = std::min(smallest_after_jump, glm::length(jb[t] - ja[t]));
  EXPECT_LT(smallest_after_jump, 1e-9);
  EXPECT_GT(largest, 0.1 * ik.max_ik_shift);  // (the legs did take part of the jump first)
  // straight legs (gliding_motion's T-pose) cannot lengthen: finite, and the feet stay at their height
  Motion straight = gliding_motion(s, 30, contacts);
  for (int t = 0; t < 30; ++t) straight.pos(t, 0).x += (t % 2 ? 0.01 : -0.01);
  fk_in_place(straight, s);
  Motion straight_ik = straight;
  foot_lock(straight_ik, s, contacts);
  const std::vector<glm::dvec3> sf = posed_joint(straight_ik, s, foot_l), s0 = posed_joint(straight, s, foot_l);
  for (int t = 0; t < 30; ++t) {
    EXPECT_TRUE(std::isfinite(sf[t].x + sf[t].y + sf[t].z));
    EXPECT_GE(sf[t].y, s0[t].y - 1e-9) << "frame " << t;
  }
}

TEST(FootLock, LiftsFeetOutOfTheFloor) {
  const Skeleton& s = skeleton();
  std::vector<bool> contacts;
  Motion m = gliding_motion(s, 10, contacts);
  for (auto& p : m.positions) p.y -= 0.05;  // 4 cm below the floor
  FootLockOptions opt;
  foot_lock(m, s, std::vector<bool>(contacts.size(), false), opt);
  for (int t = 0; t < 10; ++t) {
    double lowest = 1e9;
    for (int k : s.contact_joints) lowest = std::min(lowest, m.pos(t, k).y);
    EXPECT_NEAR(lowest, 0.0, 1e-12);
  }
}

// Against the Python reference (bpc_ref.foot_lock, golden case pipeline_foot_lock): the SYNTHETIC walk's
// features made to skate (root velocity scaled and wobbling, a 0.5 m root jump under a planted foot, the root
// below the floor; contact channels from the feet's heights, two of them on a foot in the air) go through
// features_to_motion + foot_lock with foot_contacts as the pipeline does, for the default options, without the
// legs' IK, without smoothing (max_ik_shift 0.15, and 0.4: legs stretched to their reach) and a strict set (low
// contact height, short release, small max_ik_shift, no floor). Positions to 1e-6 m and rotation matrices to
// 1e-6: the float32 storage of the references (positions up to ~5 m: half an ulp is 2.4e-7 m; in float64 the
// two agree to ~1e-13); the golden's generator checks that no branch of the lock is within rounding of its
// threshold.
TEST(FootLock, MatchesPython) {
  const Skeleton& s = skeleton();
  const test::Golden g("pipeline_foot_lock");
  const Mat f = g.in("features");
  const std::vector<bool> contacts = foot_contacts(f, s);
  int cases = 0, turning = 0;
  for (const std::string& key : g.z.names()) {
    if (key.rfind("in.options.", 0) != 0) continue;
    const std::string name = key.substr(std::strlen("in.options."));
    SCOPED_TRACE(name);
    // [max_contact_height, smooth_frames, floor, leg_ik, release_frames, max_ik_shift]
    const std::vector<double> prm = g.z.at(key).values<double>();
    ASSERT_EQ(prm.size(), 6u);
    FootLockOptions opt;
    opt.max_contact_height = prm[0];
    opt.smooth_frames = static_cast<int>(prm[1]);
    opt.floor = prm[2] != 0;
    opt.leg_ik = prm[3] != 0;
    opt.release_frames = static_cast<int>(prm[4]);
    opt.max_ik_shift = prm[5];
    const Motion before = features_to_motion(f, s);
    Motion m = before;
    foot_lock(m, s, contacts, opt);
    const std::vector<double> rp = g.out("positions." + name).values<double>();
    const std::vector<double> rr = g.out("rotations." + name).values<double>();
    ASSERT_EQ(rp.size(), m.positions.size() * 3);
    ASSERT_EQ(rr.size(), m.rotations.size() * 9);
    double ep = 0, er = 0, moved = 0, turned = 0;
    for (size_t i = 0; i < m.positions.size(); ++i)
      for (int a = 0; a < 3; ++a) {
        ep = std::max(ep, std::abs(m.positions[i][a] - rp[3 * i + a]));
        moved = std::max(moved, std::abs(m.positions[i][a] - before.positions[i][a]));
      }
    for (size_t i = 0; i < m.rotations.size(); ++i)
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) {  // the reference [..., 3, 3] is row-major
          er = std::max(er, std::abs(at(m.rotations[i], r, c) - rr[9 * i + 3 * r + c]));
          turned = std::max(turned, std::abs(at(m.rotations[i], r, c) - at(before.rotations[i], r, c)));
        }
    std::printf("[ golden ] foot lock (%s): positions %.3g m, rotations %.3g (the lock moved joints up to %.3g m, "
                "turned rotation entries up to %.3g)\n", name.c_str(), ep, er, moved, turned);
    EXPECT_LE(ep, 1e-6);
    EXPECT_LE(er, 1e-6);
    EXPECT_GT(moved, 0.1);  // the case is not trivial: the lock does move the body ...
    if (!opt.leg_ik) {
      EXPECT_EQ(turned, 0.0);
    }
    turning += turned > 0.01;  // ... and the legs (not in no_smooth: the holder is exact, the other foot let go)
    ++cases;
  }
  EXPECT_EQ(cases, 5);
  EXPECT_EQ(turning, 3);
}

TEST(Skeleton, ControlFeaturesKeepTheFrameCount) {
  const Skeleton& s = skeleton();
  // a moving motion: the root walks and turns, an elbow bends
  const int T = 12;
  Motion m(T, s.n_joints(), s.fps);
  m.offsets = s.offsets;
  std::vector<glm::dvec3> root(T);
  for (int t = 0; t < T; ++t) {
    root[t] = glm::dvec3(0.03 * t, 0.9 + 0.01 * std::sin(t), 0.05 * t);
    m.rot(t, 0) = rot_y(0.05 * t);
    m.rot(t, 7) = rot_y(0.2 * t) * m.rot(t, 7);
  }
  m.positions = fk(s.parents, root, m.rotations, m.offsets);
  const std::string path = ::testing::TempDir() + "bpc_control_len.bvh";
  write_bvh(path, m, s);
  const Mat plain = bvh_to_features(path, s);
  const Mat full = bvh_to_control_features(path, s);
  EXPECT_EQ(plain.rows(), T - 1);
  ASSERT_EQ(full.rows(), T);
  EXPECT_LT((full.topRows(T - 1) - plain).cwiseAbs().maxCoeff(), 1e-6f);
  EXPECT_THROW(extended_by_one_frame(Motion(1, s.n_joints(), s.fps)), Error);
  std::remove(path.c_str());
}

// ---- issue #12: memory and time bounds of the BVH reader ------------------------------------------------
// The header's frame count is a claim: nothing is reserved from it (Frames: 100000000 used to reserve ~100 GB).
TEST(Skeleton, BvhFrameCountIsBoundedAndNotTrusted) {
  const std::vector<std::string> L = split_lines(synthetic_text());
  const int f0 = first_frame_line(L);
  std::vector<std::string> v = L;
  v[f0 - 2] = "Frames: 100000000";
  const std::string msg = error_of([&] { parse_bvh(join_lines(v), "huge.bvh"); });
  EXPECT_NE(msg.find("huge.bvh:" + std::to_string(f0 - 1) + ": more than 100000 frames"), std::string::npos) << msg;
  v[f0 - 2] = "Frames: 100000";  // allowed, but the file holds fewer lines: refused without a 100000-frame reserve
  EXPECT_NE(error_of([&] { parse_bvh(join_lines(v), "short.bvh"); }).find("header says 100000 frames but only"),
            std::string::npos);
}

// A 1 fps file resamples 20x at 20 fps: the resampled length has the same budget (272 KB used to become 1 GB).
TEST(Skeleton, BvhResampledLengthIsBounded) {
  const Skeleton& s = skeleton();
  std::vector<std::string> L = split_lines(synthetic_text());
  const int f0 = first_frame_line(L);
  const std::string frame = L[f0];
  std::vector<std::string> v(L.begin(), L.begin() + f0);
  v[f0 - 2] = "Frames: 6000";  // 5999 s at 1 fps -> 119,981 frames at 20 fps
  v[f0 - 1] = "Frame Time: 1";
  for (int t = 0; t < 6000; ++t) v.push_back(frame);
  const std::string msg = error_of([&] { bvh_to_motion(parse_bvh(join_lines(v), "slow.bvh"), s); });
  EXPECT_NE(msg.find("slow.bvh: 6000 frames at 1 fps resample to 119981 frames at 20 fps, more than the limit of 100000"),
            std::string::npos)
      << msg;
}

// The duplicate-joint check is linear (100,000 nested joints used to take minutes).
TEST(Skeleton, ManyNestedJointsParseInLinearTime) {
  const int n = 50000;
  std::string t = "HIERARCHY\nROOT j0\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n";
  for (int i = 1; i < n; ++i) t += "JOINT j" + std::to_string(i) + "\n{\nOFFSET 0 1 0\n";
  t += "End Site\n{\nOFFSET 0 1 0\n}\n";
  for (int i = 0; i < n; ++i) t += "}\n";
  t += "MOTION\nFrames: 1\nFrame Time: 0.05\n0 0 0\n";
  const std::clock_t c0 = std::clock();  // CPU time: the test machine may be shared
  const Bvh b = parse_bvh(t, "deep.bvh");
  const double s = static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
  EXPECT_EQ(b.joints.size(), static_cast<size_t>(n));
  EXPECT_LT(s, 5.0) << "parse of " << n << " nested joints took " << s << " s CPU";  // quadratic: about a minute
  const std::string dup = "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nJOINT b\n{\nOFFSET 0 0 0\n}\nJOINT a\n{\nOFFSET 0 0 0\n}\n}\n"
                          "MOTION\nFrames: 1\nFrame Time: 0.05\n\n";
  EXPECT_NE(error_of([&] { parse_bvh(dup, "dup.bvh"); }).find("dup.bvh:9: duplicate joint name: 'JOINT a'"),
            std::string::npos);
}

// Finite but absurd values (1e300) used to pass and become non-finite features later.
TEST(Skeleton, AbsurdBvhValuesAreRefused) {
  const std::vector<std::string> L = split_lines(synthetic_text());
  const int f0 = first_frame_line(L);
  std::vector<std::string> v = L;
  v[f0 + 1] = "1e300" + L[f0 + 1].substr(L[f0 + 1].find(' '));
  EXPECT_NE(error_of([&] { parse_bvh(join_lines(v), "big.bvh"); })
                .find("big.bvh:" + std::to_string(f0 + 2) + ": absurd value '1e300' in motion data (|v| > 1e6)"),
            std::string::npos);
  const std::string off = "HIERARCHY\nROOT a\n{\nOFFSET 0 -2e7 0\n}\nMOTION\nFrames: 1\nFrame Time: 0.05\n\n";
  EXPECT_NE(error_of([&] { parse_bvh(off, "off.bvh"); }).find("off.bvh:4: absurd OFFSET value '-2e7'"), std::string::npos);
}

// BVH units and end sites: --units m divides every length by 100; leaf joints end in non-zero End Sites.
TEST(Skeleton, BvhMetresAndEndSites) {
  const Skeleton& s = skeleton();
  Motion m = features_to_motion(mat2(gold().at("features")), s);
  BvhWriteOptions cm, metres;
  metres.metres = true;
  const Bvh a = parse_bvh(motion_to_bvh(m, s, cm), "cm.bvh"), b = parse_bvh(motion_to_bvh(m, s, metres), "m.bvh");
  ASSERT_EQ(a.joints.size(), b.joints.size());
  for (size_t j = 0; j < a.joints.size(); ++j)
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(a.joints[j].offset[c], 100.0 * b.joints[j].offset[c], 1e-3);
  for (int t = 0; t < a.n_frames; ++t)  // root position channels of Hips (columns 6..8)
    for (int c = 6; c < 9; ++c)
      EXPECT_NEAR(a.motion[static_cast<size_t>(t) * a.n_channels + c], 100.0 * b.motion[static_cast<size_t>(t) * b.n_channels + c], 1e-3);
  // every End Site OFFSET is non-zero (no zero-length bones in importers), one per leaf joint
  const std::vector<std::string> lines = split_lines(motion_to_bvh(m, s));
  int ends = 0;
  for (size_t i = 0; i + 2 < lines.size(); ++i)
    if (lines[i].find("End Site") != std::string::npos) {
      ++ends;
      std::istringstream is(lines[i + 2]);
      std::string key;
      double x, y, z;
      is >> key >> x >> y >> z;
      EXPECT_EQ(key, "OFFSET");
      EXPECT_GE(std::sqrt(x * x + y * y + z * z), 5.0 - 1e-6) << lines[i - 3];  // >= 5 cm
    }
  int leaves = 0;
  for (int j = 0; j < s.n_joints(); ++j)
    if (std::find(s.parents.begin(), s.parents.end(), j) == s.parents.end()) ++leaves;
  EXPECT_EQ(ends, leaves);
}

namespace {
// The binary buffer of a .gltf with an embedded data: URI.
std::vector<unsigned char> gltf_buffer(const nlohmann::json& g) {
  const std::string uri = g["buffers"][0]["uri"];
  const std::string prefix = "data:application/octet-stream;base64,";
  EXPECT_EQ(uri.compare(0, prefix.size(), prefix), 0);
  std::vector<unsigned char> out;
  unsigned val = 0;  // only the low 24 bits matter: masked, so the shift never overflows (UBSan)
  int bits = -8;
  for (size_t i = prefix.size(); i < uri.size() && uri[i] != '='; ++i) {
    const char c = uri[i];
    const int d = c >= 'A' && c <= 'Z' ? c - 'A' : c >= 'a' && c <= 'z' ? c - 'a' + 26 : c >= '0' && c <= '9' ? c - '0' + 52 : c == '+' ? 62 : 63;
    val = ((val << 6) | static_cast<unsigned>(d)) & 0xffffffu;
    bits += 6;
    if (bits >= 0) {
      out.push_back(static_cast<unsigned char>((val >> bits) & 0xff));
      bits -= 8;
    }
  }
  return out;
}
std::vector<float> gltf_floats(const nlohmann::json& g, const std::vector<unsigned char>& buf, int accessor) {
  const auto& a = g["accessors"][accessor];
  const auto& v = g["bufferViews"][a["bufferView"].get<int>()];
  EXPECT_EQ(a["componentType"], 5126);
  std::vector<float> out(v["byteLength"].get<size_t>() / 4);
  std::memcpy(out.data(), buf.data() + v["byteOffset"].get<size_t>(), out.size() * 4);
  return out;
}
}  // namespace

// glTF: skin over the 21 joints, one animation of T keyframes; the node transforms at frame t give FK.
TEST(Skeleton, GltfSkinAnimationAndFk) {
  const Skeleton& s = skeleton();
  const Motion m = features_to_motion(mat2(gold().at("features")), s);
  const int J = s.n_joints(), T = m.n_frames;
  const nlohmann::json g = nlohmann::json::parse(motion_to_gltf(m, s));
  EXPECT_EQ(g["asset"]["version"], "2.0");
  ASSERT_EQ(g["nodes"].size(), static_cast<size_t>(J + 1));  // joints + the mesh node
  for (int j = 0; j < J; ++j) EXPECT_EQ(g["nodes"][j]["name"], s.names[j]);
  ASSERT_EQ(g["skins"][0]["joints"].size(), static_cast<size_t>(J));
  const auto& anim = g["animations"][0];
  ASSERT_EQ(anim["channels"].size(), static_cast<size_t>(J + 1));  // root translation + J rotations
  const std::vector<unsigned char> buf = gltf_buffer(g);
  EXPECT_EQ(buf.size(), g["buffers"][0]["byteLength"].get<size_t>());
  const std::vector<float> times = gltf_floats(g, buf, anim["samplers"][0]["input"]);
  ASSERT_EQ(times.size(), static_cast<size_t>(T));
  EXPECT_NEAR(times[T - 1], (T - 1) / 20.0, 1e-6);
  // rotations and root translation per node
  std::vector<std::vector<float>> rot(J), tr;
  for (const auto& c : anim["channels"]) {
    const int node = c["target"]["node"], sampler = c["sampler"];
    const std::vector<float> out = gltf_floats(g, buf, anim["samplers"][sampler]["output"]);
    if (c["target"]["path"] == "translation") {
      EXPECT_EQ(node, 0);
      tr.push_back(out);
    } else {
      rot[node] = out;
    }
  }
  ASSERT_EQ(tr.size(), 1u);
  // FK through the glTF transforms = skel::fk of the motion's rotations and offsets
  std::vector<glm::dvec3> root(T);
  for (int t = 0; t < T; ++t) root[t] = m.pos(t, 0);
  const std::vector<glm::dvec3> ref = fk(s.parents, root, m.rotations, m.offsets);
  double err = 0;
  for (int t = 0; t < T; ++t) {
    std::vector<glm::dmat3> G(J);
    std::vector<glm::dvec3> P(J);
    for (int j = 0; j < J; ++j) {
      const float* q = rot[j].data() + 4 * t;
      EXPECT_NEAR(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3], 1.0, 1e-5);
      const glm::dmat3 R = quat_to_mat(glm::dquat(q[3], q[0], q[1], q[2]));
      const auto& nt = g["nodes"][j]["translation"];
      const glm::dvec3 off(nt[0].get<double>(), nt[1].get<double>(), nt[2].get<double>());
      if (s.parents[j] < 0) {
        P[j] = glm::dvec3(tr[0][3 * t], tr[0][3 * t + 1], tr[0][3 * t + 2]);
        G[j] = R;
      } else {
        P[j] = P[s.parents[j]] + G[s.parents[j]] * off;
        G[j] = G[s.parents[j]] * R;
      }
      err = std::max(err, glm::length(P[j] - ref[static_cast<size_t>(t) * J + j]));
    }
  }
  EXPECT_LE(err, 1e-4);
  // GLB: header, the JSON chunk, the BIN chunk
  GltfWriteOptions bin;
  bin.binary = true;
  const std::string glb = motion_to_gltf(m, s, bin);
  ASSERT_GE(glb.size(), 28u);
  EXPECT_EQ(glb.substr(0, 4), "glTF");
  std::uint32_t len = 0, json_len = 0;
  std::memcpy(&len, glb.data() + 8, 4);
  std::memcpy(&json_len, glb.data() + 12, 4);
  EXPECT_EQ(len, glb.size());
  EXPECT_EQ(glb.substr(16, 4), "JSON");
  const nlohmann::json gj = nlohmann::json::parse(glb.substr(20, json_len));
  EXPECT_FALSE(gj["buffers"][0].contains("uri"));
  EXPECT_EQ(glb.substr(20 + json_len + 4, 3), std::string("BIN"));
  Motion bad = m;
  bad.rotations.pop_back();
  EXPECT_THROW(motion_to_gltf(bad, s), Error);
}
