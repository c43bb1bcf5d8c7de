// tests/test_render.cpp - bpc/skeleton/render.hpp: the PNG file is valid (signature, chunk CRCs, IHDR, the
// inflated IDAT equals the raster), the SVG is well-formed, the filmstrip changes when the motion or the
// highlight changes and is the same for the same input, the phase plot likewise, bad input is an error.
#include <gtest/gtest-spi.h>
#include <gtest/gtest.h>

#include <zlib.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "bpc/skeleton/render.hpp"

namespace {

using bpc::render::Canvas;
using bpc::render::Poses;

std::uint32_t be32(const std::string& s, size_t at) {
  return (std::uint32_t(static_cast<unsigned char>(s[at])) << 24) | (std::uint32_t(static_cast<unsigned char>(s[at + 1])) << 16) |
         (std::uint32_t(static_cast<unsigned char>(s[at + 2])) << 8) | std::uint32_t(static_cast<unsigned char>(s[at + 3]));
}

struct Chunk {
  std::string type, data;
};

// Parses a PNG into its chunks, checking the signature and every CRC; fails the test otherwise.
std::vector<Chunk> png_chunks(const std::string& png) {
  std::vector<Chunk> out;
  EXPECT_GE(png.size(), 8u);
  EXPECT_EQ(png.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  size_t at = 8;
  while (at + 12 <= png.size()) {
    const std::uint32_t len = be32(png, at);
    EXPECT_LE(at + 12 + len, png.size());
    if (at + 12 + len > png.size()) break;
    const std::string td = png.substr(at + 4, 4 + len);
    const std::uint32_t crc = static_cast<std::uint32_t>(crc32(0L, reinterpret_cast<const Bytef*>(td.data()), static_cast<uInt>(td.size())));
    EXPECT_EQ(be32(png, at + 8 + len), crc) << "CRC of chunk " << td.substr(0, 4);
    out.push_back({td.substr(0, 4), td.substr(4)});
    at += 12 + len;
  }
  EXPECT_EQ(at, png.size()) << "trailing bytes after the last chunk";
  return out;
}

// The raster of a PNG written by encode_png (RGB 8-bit, filter 0 rows).
std::vector<std::uint8_t> png_pixels(const std::string& png, int& w, int& h) {
  const auto chunks = png_chunks(png);
  EXPECT_GE(chunks.size(), 3u);
  EXPECT_EQ(chunks.front().type, "IHDR");
  EXPECT_EQ(chunks.back().type, "IEND");
  const std::string& ih = chunks.front().data;
  EXPECT_EQ(ih.size(), 13u);
  w = static_cast<int>(be32(ih, 0)), h = static_cast<int>(be32(ih, 4));
  EXPECT_EQ(ih.substr(8), std::string("\x08\x02\x00\x00\x00", 5));
  std::string z;
  for (const auto& c : chunks)
    if (c.type == "IDAT") z += c.data;
  std::vector<std::uint8_t> raw((static_cast<size_t>(w) * 3 + 1) * h);
  uLongf n = static_cast<uLongf>(raw.size());
  EXPECT_EQ(uncompress(raw.data(), &n, reinterpret_cast<const Bytef*>(z.data()), static_cast<uLong>(z.size())), Z_OK);
  EXPECT_EQ(n, raw.size());
  std::vector<std::uint8_t> px;
  for (int y = 0; y < h; ++y) {
    EXPECT_EQ(raw[static_cast<size_t>(y) * (w * 3 + 1)], 0) << "filter byte of row " << y;
    px.insert(px.end(), raw.begin() + static_cast<long>(y) * (w * 3 + 1) + 1, raw.begin() + static_cast<long>(y + 1) * (w * 3 + 1));
  }
  return px;
}

// A minimal XML well-formedness check of the SVG we write: declaration, balanced tags, quoted attributes,
// no bare '<' or '&' in text; counts the elements of each name.
bool well_formed(const std::string& x, std::map<std::string, int>& count) {
  size_t i = 0;
  if (x.rfind("<?xml", 0) != 0) return false;
  i = x.find("?>");
  if (i == std::string::npos) return false;
  i += 2;
  std::vector<std::string> stack;
  bool root_seen = false;
  while (i < x.size()) {
    if (x[i] == '<') {
      const size_t e = x.find('>', i);
      if (e == std::string::npos) return false;
      std::string tag = x.substr(i + 1, e - i - 1);
      if (tag.find('<') != std::string::npos) return false;
      if (std::count(tag.begin(), tag.end(), '"') % 2) return false;
      if (!tag.empty() && tag[0] == '/') {
        if (stack.empty() || stack.back() != tag.substr(1)) return false;
        stack.pop_back();
      } else {
        const bool empty = !tag.empty() && tag.back() == '/';
        const std::string name = tag.substr(0, tag.find_first_of(" /"));
        if (stack.empty() && root_seen) return false;
        root_seen = true;
        ++count[name];
        if (!empty) stack.push_back(name);
      }
      i = e + 1;
    } else {
      if (x[i] == '&') {
        const size_t e = x.find(';', i);
        if (e == std::string::npos) return false;
        const std::string ent = x.substr(i, e - i + 1);
        if (ent != "&amp;" && ent != "&lt;" && ent != "&gt;" && ent != "&quot;") return false;
      } else if (x[i] == '>') {
        return false;
      } else if (stack.empty() && !std::isspace(static_cast<unsigned char>(x[i]))) {
        return false;
      }
      ++i;
    }
  }
  return stack.empty() && root_seen;
}

const bpc::skel::Skeleton& skeleton() {
  static const bpc::skel::Skeleton s = bpc::skel::Skeleton::load(std::string(BPC_DATA_DIR) + "/skeleton.json");
  return s;
}

// The rest pose (forward kinematics of the rest offsets) over T frames, the root walking along +Z; `wave`
// lifts the right hand and forearm (Hand_R, LowerArm_R) more each frame.
Poses rest_motion(int T, double wave) {
  const auto& s = skeleton();
  const int J = s.n_joints();
  Poses p{T, J, s.fps, {}};
  for (int t = 0; t < T; ++t) {
    std::vector<glm::dvec3> at(J);
    for (int j = 0; j < J; ++j) {
      at[j] = j == 0 ? glm::dvec3(0, 0.95, 0.05 * t) : at[s.parents[j]] + s.offsets[j];
      if (s.names[j] == "Hand_R" || s.names[j] == "LowerArm_R") at[j].y += wave * t / T;
    }
    p.pos.insert(p.pos.end(), at.begin(), at.end());
  }
  return p;
}

size_t count_colour(const std::vector<std::uint8_t>& px, std::uint8_t r, std::uint8_t g, std::uint8_t b) {
  size_t n = 0;
  for (size_t i = 0; i + 2 < px.size(); i += 3) n += px[i] == r && px[i + 1] == g && px[i + 2] == b;
  return n;
}

}  // namespace

TEST(Render, PngIsValidAndHoldsTheRaster) {
  Canvas c(41, 23, {255, 255, 255});
  c.line(4, 11.5, 36, 11.5, {200, 0, 0}, 3);
  c.disc(8, 5, 2, {0, 0, 200});
  c.text(2, 21, "A1", {0, 0, 0}, 7);
  const std::string png = c.png();
  int w = 0, h = 0;
  const auto px = png_pixels(png, w, h);
  EXPECT_EQ(w, 41);
  EXPECT_EQ(h, 23);
  EXPECT_EQ(px, c.pixels());
  // the line's middle is red, far from it white
  const auto at = [&](int x, int y) { return &px[(static_cast<size_t>(y) * w + x) * 3]; };
  EXPECT_EQ(at(20, 11)[0], 200);
  EXPECT_EQ(at(20, 11)[1], 0);
  EXPECT_EQ(at(30, 2)[0], 255);
  EXPECT_EQ(at(30, 2)[2], 255);
  EXPECT_GT(count_colour(px, 0, 0, 0), 10u);  // the text
  // a corrupted byte breaks a CRC
  std::string bad = png;
  bad[bad.size() / 2] ^= 1;
  EXPECT_NONFATAL_FAILURE(png_chunks(bad), "CRC");
}

TEST(Render, SvgIsWellFormedAndEscapesText) {
  Canvas c(100, 50);
  c.line(0, 0, 10, 10, {1, 2, 3}, 2);
  c.polyline({{0, 0}, {5, 5}, {9, 1}}, {4, 5, 6}, 1);
  c.rect(1, 1, 20, 10, {7, 8, 9}, 1);
  c.text(5, 40, "a<b & \"c\">", {0, 0, 0}, 7, bpc::render::Anchor::Middle);
  const std::string svg = c.svg();
  std::map<std::string, int> n;
  EXPECT_TRUE(well_formed(svg, n)) << svg;
  EXPECT_EQ(n["svg"], 1);
  EXPECT_EQ(n["polyline"], 2);
  EXPECT_EQ(n["text"], 1);
  EXPECT_NE(svg.find("a&lt;b &amp; &quot;c&quot;&gt;"), std::string::npos);
  std::map<std::string, int> m;
  EXPECT_FALSE(well_formed("<?xml version=\"1.0\"?>\n<svg><g></svg>", m));
}

TEST(Render, FilmstripChangesWithTheMotionAndTheHighlight) {
  const auto& s = skeleton();
  bpc::render::FilmstripOptions o;
  o.panels = 5;
  const Poses still = rest_motion(30, 0.0), waving = rest_motion(30, 0.5);
  const Canvas a = bpc::render::filmstrip(still, s, o);
  EXPECT_EQ(a.width(), 5 * o.panel_width);
  EXPECT_EQ(a.height(), o.panel_height);
  const std::string pa = a.png();
  EXPECT_EQ(pa, bpc::render::filmstrip(still, s, o).png());  // deterministic
  EXPECT_NE(pa, bpc::render::filmstrip(waving, s, o).png());  // another motion, another picture
  std::map<std::string, int> n;
  const std::string svg = a.svg();
  EXPECT_TRUE(well_formed(svg, n));
  EXPECT_EQ(n["circle"], 5);  // one head per panel
  // no highlight: no orange; right arm highlighted: orange pixels, and the front view differs from the side view
  EXPECT_EQ(count_colour(a.pixels(), 230, 110, 20), 0u);
  o.highlight = bpc::render::part_joints(s, {"right_arm"});
  EXPECT_EQ(o.highlight.size(), 4u);
  const Canvas h = bpc::render::filmstrip(waving, s, o);
  EXPECT_GT(count_colour(h.pixels(), 230, 110, 20), 20u);
  o.view = bpc::render::View::Front;
  EXPECT_NE(bpc::render::filmstrip(waving, s, o).png(), h.png());
  // a ghost is drawn in grey
  o.highlight.clear();
  const std::vector<std::uint8_t> g = bpc::render::filmstrip(waving, s, o, &still).pixels();
  EXPECT_GT(count_colour(g, 200, 200, 200), 20u);
  // more panels than frames: one per frame
  o.panels = 64;
  EXPECT_EQ(bpc::render::filmstrip(rest_motion(3, 0), s, o).width(), 3 * o.panel_width);
}

TEST(Render, BadInputIsAnError) {
  const auto& s = skeleton();
  bpc::render::FilmstripOptions o;
  const Poses m = rest_motion(10, 0);
  auto throws_with = [](auto&& f, const std::string& what) {
    try {
      f();
      ADD_FAILURE() << "no error, expected '" << what << "'";
    } catch (const bpc::Error& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  o.panels = 0;
  throws_with([&] { bpc::render::filmstrip(m, s, o); }, "panels 0 is outside 1 .. 64");
  o.panels = 8;
  o.panel_width = 10;
  throws_with([&] { bpc::render::filmstrip(m, s, o); }, "panel size 10 x 230");
  o.panel_width = 140;
  Poses few = m;
  few.n_joints = 3;
  throws_with([&] { bpc::render::filmstrip(few, s, o); }, "the motion has 3 joints");
  Poses nan = m;
  nan.pos[5].x = std::nan("");
  throws_with([&] { bpc::render::filmstrip(nan, s, o); }, "non-finite position");
  throws_with([&] { bpc::render::part_joints(s, {"tail"}); }, "unknown body part 'tail'");
  throws_with([] { bpc::render::view_from_string("top"); }, "unknown view 'top'");
  throws_with([] { (void)Canvas(0, 5); }, "canvas: size 0 x 5");
  Canvas c(10, 10);
  throws_with([&] { c.line(0, 0, 1e30, 5, {0, 0, 0}, 1); }, "canvas: x 1e+30 is not finite or outside");
  throws_with([&] { c.disc(std::nan(""), 0, 1, {0, 0, 0}); }, "canvas: x nan");
  throws_with([&] { c.text(0, 0, "x", {0, 0, 0}, 0); }, "at size 0");
  c.line(-500, -500, 900, 700, {0, 0, 0}, 3);  // far outside the canvas: clipped
  EXPECT_EQ(c.pixels().size(), 300u);
  throws_with([] { bpc::render::encode_png(2, 2, std::vector<std::uint8_t>(5)); }, "5 bytes for 2 x 2");
  bpc::phase::PhaseParams a(10, 5, 2), b(10, 4, 2);
  bpc::render::PhasePlotOptions po;
  po.parts = {"a", "b", "c", "d", "e"};
  throws_with([&] { bpc::render::phase_plot({}, po); }, "0 series");
  throws_with([&] { bpc::render::phase_plot({{"x", &a}, {"y", &b}}, po); }, "'y' has 4 parts x 2 channels");
  po.parts.pop_back();
  throws_with([&] { bpc::render::phase_plot({{"x", &a}}, po); }, "4 part names for 5 parts");
  po.parts.push_back("e");
  a.F(3, 2) = std::nanf("");
  throws_with([&] { bpc::render::phase_plot({{"x", &a}}, po); }, "series 'x' has a non-finite A, F or S");
}

TEST(Render, PhasePlotDrawsEveryPartParameterAndChannel) {
  bpc::phase::PhaseParams a(40, 5, 2);
  for (int t = 0; t < 40; ++t)
    for (int c = 0; c < 10; ++c) a.A(t, c) = 0.5f + 0.01f * c, a.F(t, c) = 1.0f, a.S(t, c) = 0.01f * t;
  bpc::phase::PhaseParams b = a;
  b.A *= 1.5f;
  bpc::render::PhasePlotOptions o;
  o.parts = {"left_up", "right_up", "left_low", "right_low", "trunk"};
  const Canvas one = bpc::render::phase_plot({{"before", &a}}, o);
  const Canvas two = bpc::render::phase_plot({{"before", &a}, {"after", &b}}, o);
  std::map<std::string, int> n1, n2;
  EXPECT_TRUE(well_formed(one.svg(), n1));
  EXPECT_TRUE(well_formed(two.svg(), n2));
  // legend swatch(es) + 3 parameters x 5 parts x 2 channels per series
  EXPECT_EQ(n1["polyline"], 1 + 3 * 5 * 2);
  EXPECT_EQ(n2["polyline"], 2 + 2 * 3 * 5 * 2);
  EXPECT_NE(one.png(), two.png());
  EXPECT_EQ(one.png(), bpc::render::phase_plot({{"before", &a}}, o).png());
  int w = 0, h = 0;
  png_pixels(two.png(), w, h);
  EXPECT_EQ(w, two.width());
  EXPECT_EQ(h, two.height());
}
