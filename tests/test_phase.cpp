// Phase tests: body parts, manifold and edits against tools/bpc_ref/phase.py (golden case pipeline_phase,
// float64 reference on float32-representable random parameters), and the edit-string parser against
// parse_edit (pipeline_phase.json). Tolerances (|err| / (1 + |ref|)): parameters 1e-6 (one float32 rounding
// of values up to ~30 cycles), manifold 1e-5 (cos / sin of a float32 phase of up to ~30 cycles).
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>

#include "bpc/core/npz.hpp"
#include "bpc/phase/all.hpp"
#include "golden.hpp"

using namespace bpc;
using namespace bpc::phase;

namespace {

struct PhaseGolden {
  NpzFile z = NpzFile::load(test::data_path("golden/pipeline_phase.npz"));
  nlohmann::json meta;
  PhaseGolden() {
    std::ifstream f(test::data_path("golden/pipeline_phase.json"));
    meta = nlohmann::json::parse(f);
  }
  PhaseParams params() const {
    const int T = meta["T"], K = meta["K"];
    PhaseParams p(T, 5, K);
    Mat* m[4] = {&p.A, &p.F, &p.S, &p.B};
    for (int i = 0; i < 4; ++i) {
      std::vector<float> v = z.at(std::string("in.") + "AFSB"[i]).values<float>();
      *m[i] = ConstMatMap(v.data(), T, 5 * K);
    }
    return p;
  }
};

double scaled_err(const Mat& got, const NpyArray& ref) {
  std::vector<double> r = ref.values<double>();
  EXPECT_EQ(static_cast<size_t>(got.size()), r.size());
  double e = 0;
  for (size_t i = 0; i < r.size() && i < static_cast<size_t>(got.size()); ++i)
    e = std::max(e, std::abs(double(got.data()[i]) - r[i]) / (1 + std::abs(r[i])));
  return e;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(BodyParts, ResolveAndErrors) {
  const BodyParts& bp = BodyParts::standard();
  EXPECT_EQ(bp.size(), 5);
  EXPECT_EQ(bp.parts()[0], "left_up");
  EXPECT_EQ(bp.resolve("right_arm"), (std::vector<int>{1}));
  EXPECT_EQ(bp.resolve("legs"), (std::vector<int>{2, 3}));
  EXPECT_EQ(bp.resolve("all"), (std::vector<int>{0, 1, 2, 3, 4}));
  EXPECT_EQ(bp.resolve("trunk"), (std::vector<int>{4}));
  EXPECT_EQ(bp.known_names().size(), 12u);
  // the message of phase.resolve_part
  EXPECT_EQ(error_of([&] { bp.resolve("tail"); }),
            "unknown body part 'tail' (known: all, arms, left_arm, left_leg, left_low, left_up, legs, right_arm, "
            "right_leg, right_low, right_up, trunk)");
  EXPECT_THROW(BodyParts({"a", "a"}, {}, {}), Error);
  EXPECT_THROW(BodyParts({"a"}, {{"b", "c"}}, {}), Error);
}

TEST(Phase, ManifoldMatchesPython) {
  PhaseGolden g;
  PhaseParams p = g.params();
  Mat m = manifold(p, false), mb = manifold(p, true);
  EXPECT_EQ(m.cols(), 20);
  EXPECT_EQ(mb.cols(), 30);
  EXPECT_LE(scaled_err(m, g.z.at("manifold")), 1e-6);
  EXPECT_LE(scaled_err(mb, g.z.at("manifold_b")), 1e-6);
  EXPECT_EQ(manifold_width(5, 2, true), 30);
}

TEST(Phase, EditWeightsMatchPython) {
  PhaseGolden g;
  const int T = g.meta["T"];
  int n = 0;
  for (const auto& w : g.meta["weights"]) {
    std::optional<int> s, e;
    if (!w[0].is_null()) s = w[0].get<int>();
    if (!w[1].is_null()) e = w[1].get<int>();
    std::vector<double> got = edit_weights(T, s, e, w[2].get<int>());
    std::vector<double> ref = g.z.at("weights." + std::to_string(n++)).values<double>();
    ASSERT_EQ(got.size(), ref.size());
    for (size_t i = 0; i < got.size(); ++i) EXPECT_DOUBLE_EQ(got[i], ref[i]) << "frame " << i;
  }
  EXPECT_EQ(error_of([] { edit_weights(30, 10, 40, 0); }), "edit frame range [10, 40) is outside the clip of 30 frames");
  EXPECT_THROW(edit_weights(30, 10, 10, 0), Error);
  EXPECT_THROW(edit_weights(30, -1, 5, 0), Error);
  EXPECT_THROW(edit_weights(30, 0, 5, -2), Error);
}

// Every edit kind (A, F with re-integration, S, B), channel selection, frame ranges with blend, combos.
TEST(Phase, EditsMatchPython) {
  PhaseGolden g;
  PhaseParams p = g.params();
  for (const auto& c : g.meta["edit_cases"]) {
    const std::string name = c["name"];
    std::vector<PhaseEdit> edits;
    for (const auto& t : c["edits"]) edits.push_back(parse_edit(t.get<std::string>()));
    const bool wo = c["with_offset"];
    PhaseParams r = apply_edits(p, edits, wo);
    const Mat* m[4] = {&r.A, &r.F, &r.S, &r.B};
    for (int i = 0; i < 4; ++i) {
      const double e = scaled_err(*m[i], g.z.at("edit." + name + "." + "AFSB"[i]));
      EXPECT_LE(e, 1e-6) << name << " " << "AFSB"[i];
    }
    const double e = scaled_err(manifold(r, wo), g.z.at("edit." + name + ".manifold"));
    std::printf("[ golden ] edit %-16s manifold err %.3g\n", name.c_str(), e);
    EXPECT_LE(e, 1e-5) << name;
  }
  // the input is not modified
  PhaseParams q = g.params();
  EXPECT_EQ(p.S, q.S);
}

TEST(Phase, EditErrors) {
  PhaseGolden g;
  PhaseParams p = g.params();
  auto one = [&](PhaseEdit e, bool wo = false) { return error_of([&] { apply_edits(p, {e}, wo); }); };
  PhaseEdit e;
  e.part = "right_arm";
  e.kind = 'B';
  e.value = 0.1;
  EXPECT_EQ(one(e), "edit of the offset B: this model's phase manifold does not carry B");
  EXPECT_EQ(one(e, true), "");
  e.kind = 'Q';
  EXPECT_EQ(one(e), "unknown phase parameter 'Q' (A, F, S or B)");
  e.kind = 'A';
  e.value = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(one(e).find("must be finite"), std::string::npos);
  e.value = std::numeric_limits<double>::infinity();
  EXPECT_NE(one(e).find("must be finite"), std::string::npos);
  e.value = 2;
  e.start = 20;
  e.end = 31;
  EXPECT_EQ(one(e), "edit frame range [20, 31) is outside the clip of 30 frames");
  e.start.reset();
  e.end.reset();
  e.channel = 2;
  EXPECT_EQ(one(e), "edit channel 2: the model has 2 phase channels per part");
  e.channel.reset();
  e.part = "wing";
  EXPECT_NE(one(e).find("unknown body part 'wing'"), std::string::npos);
  // validation happens before anything is applied: a bad second edit leaves no partial result
  PhaseEdit ok;
  ok.part = "arms";
  ok.value = 2;
  EXPECT_THROW(apply_edits(p, {ok, e}, false), Error);
  PhaseParams bad = p;
  bad.S.resize(3, 10);
  EXPECT_THROW(apply_edits(bad, {ok}, false), Error);
  EXPECT_THROW(manifold(bad, false), Error);
}

TEST(Phase, FrequencyEditKeepsPhaseBeforeRange) {
  PhaseGolden g;
  PhaseParams p = g.params();
  PhaseEdit e = parse_edit("left_leg.F.0*=0.5@10:20");
  PhaseParams r = apply_edits(p, {e}, false);
  const int c = r.col(2, 0);
  for (int t = 0; t < 10; ++t) {  // outside the range, before it: same phase modulo whole cycles
    const double d = r.S(t, c) - p.S(t, c);
    EXPECT_NEAR(d - std::round(d), 0.0, 1e-6) << t;
  }
  for (int t = 10; t < 20; ++t) EXPECT_FLOAT_EQ(r.F(t, c), p.F(t, c) * 0.5f);
  EXPECT_EQ(r.A, p.A);
}

// parse_edit: the accepted strings give Python's dicts; rejected ones name the text and the reason.
TEST(Phase, ParserMatchesPython) {
  PhaseGolden g;
  for (const auto& c : g.meta["parse_ok"]) {
    const std::string text = c["text"];
    PhaseEdit e = parse_edit(text);
    const auto& d = c["edit"];
    EXPECT_EQ(e.part, d["part"].get<std::string>()) << text;
    EXPECT_EQ(std::string(1, e.kind), d["kind"].get<std::string>()) << text;
    EXPECT_EQ(e.value, d["value"].get<double>()) << text;
    EXPECT_EQ(e.channel.has_value(), !d["channel"].is_null()) << text;
    if (e.channel) { EXPECT_EQ(*e.channel, d["channel"].get<int>()); }
    EXPECT_EQ(e.start.has_value(), !d["start"].is_null()) << text;
    if (e.start) { EXPECT_EQ(*e.start, d["start"].get<int>()); }
    if (e.end) { EXPECT_EQ(*e.end, d["end"].get<int>()); }
    EXPECT_EQ(e.blend, d["blend"].get<int>()) << text;
    // to_string reads back to the same edit
    PhaseEdit e2 = parse_edit(e.to_string());
    EXPECT_EQ(e2.value, e.value);
    EXPECT_EQ(e2.part, e.part);
    EXPECT_EQ(e2.start, e.start);
  }
  for (const auto& c : g.meta["parse_bad"]) {
    const std::string text = c["text"], expect = c["expect"], py = c["python"];
    const std::string msg = error_of([&] { parse_edit(text); });
    EXPECT_NE(msg.find(expect), std::string::npos) << "'" << text << "' -> '" << msg << "'";
    EXPECT_NE(msg.find("'" + text + "'"), std::string::npos) << msg;  // names the offending text
    // where Python gives the same kind of message, it is the same message
    if (expect == "cannot parse edit" || expect == "A and F are scaled" || expect == "unknown body part") {
      EXPECT_NE(msg.find(py), std::string::npos) << msg << " vs python " << py;
    }
  }
  EXPECT_THROW(parse_edit("right_arm.A.99999999999*=2"), Error);
  EXPECT_EQ(parse_edit("\tright_arm.S+=1\n").value, 1.0);
}

// Issue #12: a blend has an upper bound (it used to overflow `blend + 1` and `e - 1 + i` and write before the
// buffer), a ramp longer than the clip gives the weights of the formula, and absurd values are refused.
TEST(Phase, EditBlendIsBoundedAndRampsBeyondTheClipAreExact) {
  for (int blend : {29, 30, 31, 45, 1000, kMaxEditBlend}) {
    const std::vector<double> w = edit_weights(30, 10, 20, blend);
    for (int t = 0; t < 30; ++t) {
      const int d = t < 10 ? 10 - t : t >= 20 ? t - 19 : 0;  // distance outside [10, 20)
      const double want = d == 0 ? 1.0 : d <= blend ? 1.0 - double(d) / (double(blend) + 1.0) : 0.0;
      EXPECT_DOUBLE_EQ(w[t], want) << "blend " << blend << " frame " << t;
    }
  }
  EXPECT_NE(error_of([] { edit_weights(30, 10, 20, std::numeric_limits<int>::max()); })
                .find("edit blend must be at most 1000000 frames, got 2147483647"),
            std::string::npos);
  EXPECT_NE(error_of([] { parse_edit("right_arm.A*=2@1:5:2147483647"); })
                .find("edit 'right_arm.A*=2@1:5:2147483647': blend 2147483647 is more than 1000000 frames"),
            std::string::npos);
  EXPECT_EQ(parse_edit("right_arm.A*=2@1:5:1000000").blend, 1000000);
}

TEST(Phase, EditValuesAreBounded) {
  PhaseGolden g;
  const PhaseParams p = g.params();
  auto err = [&](const std::vector<std::string>& e) { return error_of([&] { apply_edits(p, parse_edits(e), true); }); };
  EXPECT_NE(err({"right_arm.A*=1e308"}).find("edit right_arm.A: the scale must be in [0, 1000], got 1e+308"),
            std::string::npos);
  EXPECT_NE(err({"legs.F*=1001"}).find("scale must be in [0, 1000]"), std::string::npos);
  EXPECT_NE(err({"right_arm.S+=1e300"}).find("edit right_arm.S: the shift must be in [-1000, 1000]"), std::string::npos);
  EXPECT_NE(err({"all.B+=-1e10"}).find("the shift must be in"), std::string::npos);
  PhaseEdit neg;
  neg.part = "arms";
  neg.kind = 'A';
  neg.value = -0.5;
  EXPECT_NE(error_of([&] { apply_edits(p, {neg}, false); }).find("scale must be in [0, 1000], got -0.5"),
            std::string::npos);
  // each edit in range, the product not: 1000^14 overflows float
  EXPECT_NE(err(std::vector<std::string>(14, "arms.A*=1000")).find("the edited parameters are not finite"),
            std::string::npos);
  EXPECT_EQ(err({"arms.A*=1000", "trunk.A*=0", "legs.S+=-1000", "all.B+=1000"}), "");
}
