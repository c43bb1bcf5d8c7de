// WeightMap: shape checks, missing / unknown tensors, scoping, layout conversion, synthetic weights.
#include <gtest/gtest.h>

#include <functional>

#include "bpc/core/weights.hpp"

using namespace bpc;

namespace {

std::string error_of(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const Error& e) {
    return e.what();
  }
  return "<no error>";
}

WeightMap sample() {
  std::map<std::string, NpyArray> a;
  a.emplace("enc.linear.weight", make_f32_array({2, 3}, {1, 2, 3, 4, 5, 6}));
  a.emplace("enc.linear.bias", make_f32_array({2}, {7, 8}));
  a.emplace("enc.conv.weight", make_f32_array({2, 3, 2}, {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11}));
  a.emplace("extra.thing", make_f32_array({1}, {0}));
  return WeightMap(NpzFile::from_arrays(std::move(a), "model.npz"));
}

}  // namespace

TEST(WeightMap, TakeAndScope) {
  WeightMap w = sample();
  WeightMap lin = w.scope("enc.").scope("linear.");
  EXPECT_EQ(lin.prefix(), "enc.linear.");
  EXPECT_TRUE(lin.has("weight"));
  EXPECT_EQ(lin.shape("weight"), (Shape{2, 3}));
  const Mat wt = lin.take_linear("weight", 2, 3);  // [out 2, in 3] -> [in 3, out 2]
  ASSERT_EQ(wt.rows(), 3);
  EXPECT_EQ(wt(0, 1), 4.0f);
  EXPECT_EQ(wt(2, 0), 3.0f);
  EXPECT_EQ(lin.take_vec("bias", 2)(1), 8.0f);
  const Tensor any = w.take("enc.linear.weight", {-1, 3});
  EXPECT_EQ(any.shape, (Shape{2, 3}));
}

TEST(WeightMap, ConvLayout) {
  WeightMap w = sample();
  const Mat k = w.scope("enc.conv.").take_conv1d("weight", 2, 3, 2);  // row j*in + c, col o = w[o, c, j]
  ASSERT_EQ(k.rows(), 6);
  ASSERT_EQ(k.cols(), 2);
  EXPECT_EQ(k(0 * 3 + 1, 0), 2.0f);   // w[0, 1, 0]
  EXPECT_EQ(k(1 * 3 + 2, 1), 11.0f);  // w[1, 2, 1]
}

TEST(WeightMap, WrongShapeNamesTensorAndBothShapes) {
  WeightMap w = sample();
  const std::string e = error_of([&] { w.scope("enc.linear.").take("weight", {3, 2}); });
  EXPECT_NE(e.find("model.npz"), std::string::npos) << e;
  EXPECT_NE(e.find("'enc.linear.weight'"), std::string::npos) << e;
  EXPECT_NE(e.find("[2, 3]"), std::string::npos) << e;
  EXPECT_NE(e.find("expected [3, 2]"), std::string::npos) << e;
  const std::string rank = error_of([&] { w.take("enc.linear.bias", {2, 1}); });
  EXPECT_NE(rank.find("has shape [2], expected [2, 1]"), std::string::npos) << rank;
}

TEST(WeightMap, MissingTensor) {
  WeightMap w = sample();
  const std::string e = error_of([&] { w.scope("enc.").take_linear("linear2.weight", 4, 4); });
  EXPECT_NE(e.find("missing tensor 'enc.linear2.weight'"), std::string::npos) << e;
  EXPECT_NE(e.find("[4, 4]"), std::string::npos) << e;
}

TEST(WeightMap, UnknownTensorsListed) {
  WeightMap w = sample();
  w.take("enc.linear.weight", {2, 3});
  w.take("enc.linear.bias", {2});
  const std::string e = error_of([&] { w.finish(); });
  EXPECT_NE(e.find("2 unknown tensor(s)"), std::string::npos) << e;
  EXPECT_NE(e.find("'enc.conv.weight'"), std::string::npos) << e;
  EXPECT_NE(e.find("'extra.thing'"), std::string::npos) << e;
  EXPECT_EQ(w.unused().size(), 2u);
  w.take("enc.conv.weight", {2, 3, 2});
  w.scope("extra.").take("thing", {1});  // scopes share the use tracking
  EXPECT_NO_THROW(w.finish());
  EXPECT_NO_THROW(w.check_all_used());
}

TEST(WeightMap, Synthetic) {
  WeightMap a = WeightMap::synthetic(7), b = WeightMap::synthetic(7);
  const Mat x = a.take_mat("layer.weight", 4, 16), y = b.take_mat("layer.weight", 4, 16);
  EXPECT_EQ(x, y);                                       // deterministic
  EXPECT_NE(x, a.take_mat("other.weight", 4, 16));       // name-dependent
  EXPECT_LE(x.cwiseAbs().maxCoeff(), 0.25f);             // 1 / sqrt(16)
  EXPECT_GT(x.cwiseAbs().maxCoeff(), 0.05f);
  EXPECT_NO_THROW(a.finish());
  EXPECT_THROW(a.take("bad", {-1, 3}), Error);
}
