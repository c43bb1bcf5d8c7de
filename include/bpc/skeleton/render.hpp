// bpc/skeleton/render.hpp - previews without Blender: a stick-figure filmstrip of a motion and a plot of its
// phase parameters, as PNG (written here: zlib deflate, which bpc already links for .npz) or SVG.
//
//   Canvas          a list of drawing primitives (lines, polylines, discs, rectangles, text) that becomes an SVG
//                   document (svg()) or an antialiased RGB raster (pixels()) and a PNG file (png()). The raster
//                   text is a built-in 5x7 pixel font (letters are drawn as capitals); SVG text is real text.
//   filmstrip()     N evenly spaced frames of a motion side by side, orthographic side or front view of the
//                   motion's initial heading, the ground plane y = 0 as a line with ticks every 0.5 m (they move
//                   as the figure travels), chosen joints (body parts) highlighted, optionally a second motion
//                   ("ghost", e.g. before an edit) drawn behind it in light grey.
//   phase_plot()    per body part (rows) A, F and S (columns) over time, every channel, one colour per series
//                   (e.g. a motion before and after an edit).
// Everything is deterministic: the same input gives the same bytes.
#pragma once

#include <glm/glm.hpp>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "bpc/core/error.hpp"
#include "bpc/core/tensor.hpp"
#include "bpc/phase/params.hpp"
#include "bpc/skeleton/features.hpp"
#include "bpc/skeleton/skeleton.hpp"

namespace bpc {
namespace render {

/// An sRGB colour.
struct Rgb {
  std::uint8_t r = 0, g = 0, b = 0;
};

/// Horizontal anchor of a text: its start, middle or end at the given x.
enum class Anchor { Start, Middle, End };

namespace detail {

/// The 5x7 glyph of a character, one byte per row (bit 4 = leftmost column); lower case letters are drawn as
/// capitals, characters without a glyph as a box.
inline const std::uint8_t* glyph(char c) {
  static constexpr char kChars[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789 .,-+:/()_=*%'[]|?<>#\"!;&@~^{}\\$";
  static const std::uint8_t kGlyphs[][7] = {
      {14, 17, 17, 31, 17, 17, 17}, {30, 17, 17, 30, 17, 17, 30}, {14, 17, 16, 16, 16, 17, 14},  // A B C
      {30, 17, 17, 17, 17, 17, 30}, {31, 16, 16, 30, 16, 16, 31}, {31, 16, 16, 30, 16, 16, 16},  // D E F
      {14, 17, 16, 23, 17, 17, 15}, {17, 17, 17, 31, 17, 17, 17}, {14, 4, 4, 4, 4, 4, 14},       // G H I
      {7, 2, 2, 2, 2, 18, 12},      {17, 18, 20, 24, 20, 18, 17}, {16, 16, 16, 16, 16, 16, 31},  // J K L
      {17, 27, 21, 21, 17, 17, 17}, {17, 17, 25, 21, 19, 17, 17}, {14, 17, 17, 17, 17, 17, 14},  // M N O
      {30, 17, 17, 30, 16, 16, 16}, {14, 17, 17, 17, 21, 18, 13}, {30, 17, 17, 30, 20, 18, 17},  // P Q R
      {15, 16, 16, 14, 1, 1, 30},   {31, 4, 4, 4, 4, 4, 4},       {17, 17, 17, 17, 17, 17, 14},  // S T U
      {17, 17, 17, 17, 17, 10, 4},  {17, 17, 17, 21, 21, 21, 10}, {17, 17, 10, 4, 10, 17, 17},   // V W X
      {17, 17, 17, 10, 4, 4, 4},    {31, 1, 2, 4, 8, 16, 31},                                    // Y Z
      {14, 17, 19, 21, 25, 17, 14}, {4, 12, 4, 4, 4, 4, 14},      {14, 17, 1, 2, 4, 8, 31},      // 0 1 2
      {31, 2, 4, 2, 1, 17, 14},     {2, 6, 10, 18, 31, 2, 2},     {31, 16, 30, 1, 1, 17, 14},    // 3 4 5
      {6, 8, 16, 30, 17, 17, 14},   {31, 1, 2, 4, 8, 8, 8},       {14, 17, 17, 14, 17, 17, 14},  // 6 7 8
      {14, 17, 17, 15, 1, 2, 12},                                                                // 9
      {0, 0, 0, 0, 0, 0, 0},        {0, 0, 0, 0, 0, 12, 12},      {0, 0, 0, 0, 12, 4, 8},        // space . ,
      {0, 0, 0, 31, 0, 0, 0},       {0, 4, 4, 31, 4, 4, 0},       {0, 12, 12, 0, 12, 12, 0},     // - + :
      {1, 2, 2, 4, 8, 8, 16},       {2, 4, 8, 8, 8, 4, 2},        {8, 4, 2, 2, 2, 4, 8},         // / ( )
      {0, 0, 0, 0, 0, 0, 31},       {0, 0, 31, 0, 31, 0, 0},      {0, 4, 21, 14, 21, 4, 0},      // _ = *
      {24, 25, 2, 4, 8, 19, 3},     {4, 4, 8, 0, 0, 0, 0},        {14, 8, 8, 8, 8, 8, 14},       // % ' [
      {14, 2, 2, 2, 2, 2, 14},      {4, 4, 4, 4, 4, 4, 4},        {14, 17, 1, 2, 4, 0, 4},       // ] | ?
      {2, 4, 8, 16, 8, 4, 2},       {8, 4, 2, 1, 2, 4, 8},        {10, 31, 10, 10, 31, 10, 0},   // < > #
      {10, 10, 10, 0, 0, 0, 0},     {4, 4, 4, 4, 4, 0, 4},        {0, 12, 12, 0, 12, 4, 8},      // " ! ;
      {12, 18, 20, 8, 21, 18, 13},  {14, 17, 1, 13, 21, 21, 14},  {0, 0, 8, 21, 2, 0, 0},        // & @ ~
      {4, 10, 17, 0, 0, 0, 0},      {2, 4, 4, 8, 4, 4, 2},        {8, 4, 4, 2, 4, 4, 8},         // ^ { }
      {16, 8, 8, 4, 2, 2, 1},       {4, 15, 20, 14, 5, 30, 4}};                                  // \ $
  static_assert(sizeof(kGlyphs) / sizeof(kGlyphs[0]) == sizeof(kChars) - 1, "one glyph per character");
  static const std::uint8_t kBox[7] = {31, 17, 17, 17, 17, 17, 31};
  const char u = (c >= 'a' && c <= 'z') ? static_cast<char>(c - 'a' + 'A') : c;
  for (size_t i = 0; i + 1 < sizeof(kChars); ++i)
    if (kChars[i] == u) return kGlyphs[i];
  return kBox;
}

inline void put_be32(std::string& s, std::uint32_t v) {
  for (int k = 3; k >= 0; --k) s.push_back(static_cast<char>((v >> (8 * k)) & 0xFF));
}

inline std::string xml_escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '&': o += "&amp;"; break;
      case '<': o += "&lt;"; break;
      case '>': o += "&gt;"; break;
      case '"': o += "&quot;"; break;
      default:
        // control characters are not allowed in XML 1.0 text
        if (static_cast<unsigned char>(c) >= 0x20 || c == '\t') o.push_back(c);
    }
  }
  return o;
}

inline std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.2f", v);
  return b;
}

}  // namespace detail

/// PNG (8-bit RGB, no interlace, filter 0, zlib deflate) of a raster of w x h pixels, rgb row-major.
inline std::string encode_png(int w, int h, const std::vector<std::uint8_t>& rgb) {
  BPC_CHECK(w > 0 && h > 0 && w <= 16384 && h <= 16384, "PNG: image size ", w, " x ", h, " is outside 1 .. 16384");
  BPC_CHECK(rgb.size() == static_cast<size_t>(w) * h * 3, "PNG: ", rgb.size(), " bytes for ", w, " x ", h, " RGB pixels");
  std::string raw;
  raw.reserve((static_cast<size_t>(w) * 3 + 1) * h);
  for (int y = 0; y < h; ++y) {
    raw.push_back('\0');  // filter type 0 (none)
    raw.append(reinterpret_cast<const char*>(rgb.data()) + static_cast<size_t>(y) * w * 3, static_cast<size_t>(w) * 3);
  }
  uLongf zlen = compressBound(static_cast<uLong>(raw.size()));
  std::string z(zlen, '\0');
  BPC_CHECK(compress2(reinterpret_cast<Bytef*>(&z[0]), &zlen, reinterpret_cast<const Bytef*>(raw.data()),
                      static_cast<uLong>(raw.size()), 9) == Z_OK,
            "PNG: zlib compress2 failed");
  z.resize(zlen);
  std::string out("\x89PNG\r\n\x1a\n", 8);
  auto chunk = [&](const char* type, const std::string& data) {
    detail::put_be32(out, static_cast<std::uint32_t>(data.size()));
    const std::string td = std::string(type, 4) + data;
    out += td;
    detail::put_be32(out, static_cast<std::uint32_t>(
                              crc32(0L, reinterpret_cast<const Bytef*>(td.data()), static_cast<uInt>(td.size()))));
  };
  std::string ihdr;
  detail::put_be32(ihdr, static_cast<std::uint32_t>(w));
  detail::put_be32(ihdr, static_cast<std::uint32_t>(h));
  ihdr += std::string("\x08\x02\x00\x00\x00", 5);  // 8 bits, RGB, deflate, filter 0, no interlace
  chunk("IHDR", ihdr);
  chunk("IDAT", z);
  chunk("IEND", "");
  return out;
}

/// Drawing primitives in pixel coordinates (x right, y down), rendered as SVG or as a raster / PNG.
class Canvas {
 public:
  Canvas(int width, int height, Rgb background = {255, 255, 255}) : w_(width), h_(height), bg_(background) {
    BPC_CHECK(width > 0 && height > 0 && width <= 16384 && height <= 16384, "canvas: size ", width, " x ", height,
              " is outside 1 .. 16384");
  }
  int width() const { return w_; }
  int height() const { return h_; }

  // Every coordinate, width and radius must be finite and within +-kMaxCoord pixels (bpc::Error otherwise), so
  // the raster's integer arithmetic cannot overflow; a text has at most 10000 characters of size 1 .. 1000.
  static constexpr double kMaxCoord = 1e6;

  /// A straight line of the given width (pixels), round caps.
  void line(double x0, double y0, double x1, double y1, Rgb c, double width) {
    polyline({{x0, y0}, {x1, y1}}, c, width);
  }
  /// Connected line segments through `pts` (fewer than 2 points draw nothing).
  void polyline(std::vector<std::pair<double, double>> pts, Rgb c, double width) {
    for (const auto& q : pts) check(q.first, "x"), check(q.second, "y");
    check(width, "line width");
    if (pts.size() >= 2) ops_.push_back({Op::Polyline, std::move(pts), c, width, {}, Anchor::Start, 0});
  }
  /// A filled disc.
  void disc(double x, double y, double r, Rgb c) {
    check(x, "x"), check(y, "y"), check(r, "radius");
    ops_.push_back({Op::Disc, {{x, y}}, c, r, {}, Anchor::Start, 0});
  }
  /// A rectangle outline (width > 0) or a filled rectangle (width <= 0).
  void rect(double x, double y, double w, double h, Rgb c, double width) {
    check(x, "x"), check(y, "y"), check(x + w, "x + width"), check(y + h, "y + height"), check(width, "line width");
    ops_.push_back({Op::Rect, {{x, y}, {x + w, y + h}}, c, width, {}, Anchor::Start, 0});
  }
  /// Text with its baseline at y; `size` = cap height in pixels (the raster font scales by whole pixels).
  void text(double x, double y, const std::string& s, Rgb c, int size = 7, Anchor a = Anchor::Start) {
    check(x, "x"), check(y, "y");
    BPC_CHECK(size >= 1 && size <= 1000 && s.size() <= 10000, "canvas: text of ", s.size(), " characters at size ",
              size, " (at most 10000 characters, size 1 .. 1000)");
    ops_.push_back({Op::Text, {{x, y}}, c, 0, s, a, size});
  }

  /// The SVG 1.1 document.
  std::string svg() const {
    using detail::num;
    std::string o = "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" +
                    std::to_string(w_) + "\" height=\"" + std::to_string(h_) + "\" viewBox=\"0 0 " +
                    std::to_string(w_) + " " + std::to_string(h_) + "\">\n";
    o += "<rect x=\"0\" y=\"0\" width=\"" + std::to_string(w_) + "\" height=\"" + std::to_string(h_) + "\" fill=\"" +
         hex(bg_) + "\"/>\n";
    for (const Op& p : ops_) {
      switch (p.kind) {
        case Op::Polyline: {
          std::string pts;
          for (const auto& q : p.pts) pts += (pts.empty() ? "" : " ") + num(q.first) + "," + num(q.second);
          o += "<polyline points=\"" + pts + "\" fill=\"none\" stroke=\"" + hex(p.c) + "\" stroke-width=\"" +
               num(p.w) + "\" stroke-linecap=\"round\" stroke-linejoin=\"round\"/>\n";
          break;
        }
        case Op::Disc:
          o += "<circle cx=\"" + num(p.pts[0].first) + "\" cy=\"" + num(p.pts[0].second) + "\" r=\"" + num(p.w) +
               "\" fill=\"" + hex(p.c) + "\"/>\n";
          break;
        case Op::Rect: {
          const double x = p.pts[0].first, y = p.pts[0].second, w = p.pts[1].first - x, h = p.pts[1].second - y;
          o += "<rect x=\"" + num(x) + "\" y=\"" + num(y) + "\" width=\"" + num(w) + "\" height=\"" + num(h) + "\" " +
               (p.w > 0 ? "fill=\"none\" stroke=\"" + hex(p.c) + "\" stroke-width=\"" + num(p.w) + "\""
                        : "fill=\"" + hex(p.c) + "\"") +
               "/>\n";
          break;
        }
        case Op::Text:
          o += "<text x=\"" + num(p.pts[0].first) + "\" y=\"" + num(p.pts[0].second) +
               "\" font-family=\"DejaVu Sans Mono, monospace\" font-size=\"" + num(p.size * 1.45) + "\" fill=\"" +
               hex(p.c) + "\"" +
               (p.anchor == Anchor::Middle ? " text-anchor=\"middle\"" : p.anchor == Anchor::End ? " text-anchor=\"end\"" : "") +
               ">" + detail::xml_escape(p.text) + "</text>\n";
          break;
      }
    }
    return o + "</svg>\n";
  }

  /// The raster: w x h RGB pixels, row-major, antialiased lines and discs.
  std::vector<std::uint8_t> pixels() const {
    std::vector<std::uint8_t> px(static_cast<size_t>(w_) * h_ * 3);
    for (size_t i = 0; i < px.size(); i += 3) px[i] = bg_.r, px[i + 1] = bg_.g, px[i + 2] = bg_.b;
    auto blend = [&](int x, int y, Rgb c, double a) {
      if (x < 0 || y < 0 || x >= w_ || y >= h_ || a <= 0) return;
      a = std::min(a, 1.0);
      std::uint8_t* d = &px[(static_cast<size_t>(y) * w_ + x) * 3];
      d[0] = static_cast<std::uint8_t>(std::lround(d[0] + (c.r - d[0]) * a));
      d[1] = static_cast<std::uint8_t>(std::lround(d[1] + (c.g - d[1]) * a));
      d[2] = static_cast<std::uint8_t>(std::lround(d[2] + (c.b - d[2]) * a));
    };
    for (const Op& p : ops_) {
      if (p.kind == Op::Polyline) {
        // per pixel, the coverage of the nearest segment (no double blending where segments join)
        const double r = std::max(p.w, 0.5) / 2;
        double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
        for (const auto& q : p.pts)
          x0 = std::min(x0, q.first), y0 = std::min(y0, q.second), x1 = std::max(x1, q.first), y1 = std::max(y1, q.second);
        const int bx0 = std::max(0, static_cast<int>(std::floor(x0 - r - 1))), by0 = std::max(0, static_cast<int>(std::floor(y0 - r - 1)));
        const int bx1 = std::min(w_ - 1, static_cast<int>(std::ceil(x1 + r + 1))), by1 = std::min(h_ - 1, static_cast<int>(std::ceil(y1 + r + 1)));
        if (bx0 > bx1 || by0 > by1) continue;
        const int bw = bx1 - bx0 + 1;
        std::vector<double> dist(static_cast<size_t>(bw) * (by1 - by0 + 1), 1e300);
        for (size_t s = 0; s + 1 < p.pts.size(); ++s) {
          const double ax = p.pts[s].first, ay = p.pts[s].second, ex = p.pts[s + 1].first, ey = p.pts[s + 1].second;
          const int sx0 = std::max(bx0, static_cast<int>(std::floor(std::min(ax, ex) - r - 1)));
          const int sx1 = std::min(bx1, static_cast<int>(std::ceil(std::max(ax, ex) + r + 1)));
          const int sy0 = std::max(by0, static_cast<int>(std::floor(std::min(ay, ey) - r - 1)));
          const int sy1 = std::min(by1, static_cast<int>(std::ceil(std::max(ay, ey) + r + 1)));
          const double dx = ex - ax, dy = ey - ay, L2 = dx * dx + dy * dy;
          for (int y = sy0; y <= sy1; ++y)
            for (int x = sx0; x <= sx1; ++x) {
              const double px_ = x + 0.5 - ax, py_ = y + 0.5 - ay;
              const double t = L2 > 0 ? std::clamp((px_ * dx + py_ * dy) / L2, 0.0, 1.0) : 0.0;
              const double qx = px_ - t * dx, qy = py_ - t * dy;
              double& d = dist[static_cast<size_t>(y - by0) * bw + (x - bx0)];
              d = std::min(d, std::sqrt(qx * qx + qy * qy));
            }
        }
        for (int y = by0; y <= by1; ++y)
          for (int x = bx0; x <= bx1; ++x) blend(x, y, p.c, r + 0.5 - dist[static_cast<size_t>(y - by0) * bw + (x - bx0)]);
      } else if (p.kind == Op::Disc) {
        const double cx = p.pts[0].first, cy = p.pts[0].second, r = p.w;
        for (int y = static_cast<int>(std::floor(cy - r - 1)); y <= static_cast<int>(std::ceil(cy + r + 1)); ++y)
          for (int x = static_cast<int>(std::floor(cx - r - 1)); x <= static_cast<int>(std::ceil(cx + r + 1)); ++x)
            blend(x, y, p.c, r + 0.5 - std::hypot(x + 0.5 - cx, y + 0.5 - cy));
      } else if (p.kind == Op::Rect) {
        const double x0 = p.pts[0].first, y0 = p.pts[0].second, x1 = p.pts[1].first, y1 = p.pts[1].second;
        if (p.w > 0) {
          const double h = p.w / 2;
          for (int y = static_cast<int>(std::floor(y0 - h)); y < static_cast<int>(std::ceil(y1 + h)); ++y)
            for (int x = static_cast<int>(std::floor(x0 - h)); x < static_cast<int>(std::ceil(x1 + h)); ++x) {
              const double cx = x + 0.5, cy = y + 0.5;
              const bool inside_outer = cx >= x0 - h && cx <= x1 + h && cy >= y0 - h && cy <= y1 + h;
              const bool inside_inner = cx > x0 + h && cx < x1 - h && cy > y0 + h && cy < y1 - h;
              if (inside_outer && !inside_inner) blend(x, y, p.c, 1.0);
            }
        } else {
          for (int y = static_cast<int>(std::lround(y0)); y < static_cast<int>(std::lround(y1)); ++y)
            for (int x = static_cast<int>(std::lround(x0)); x < static_cast<int>(std::lround(x1)); ++x) blend(x, y, p.c, 1.0);
        }
      } else {  // text: 5x7 glyphs scaled to the cap height, 1 column of spacing
        const int s = std::max(1, static_cast<int>(std::lround(p.size / 7.0)));
        const int n = static_cast<int>(p.text.size());
        const int tw = n * 6 * s - s;
        int x = static_cast<int>(std::lround(p.pts[0].first));
        if (p.anchor == Anchor::Middle) x -= tw / 2;
        if (p.anchor == Anchor::End) x -= tw;
        const int top = static_cast<int>(std::lround(p.pts[0].second)) - 7 * s;
        for (int i = 0; i < n; ++i) {
          const std::uint8_t* g = detail::glyph(p.text[i]);
          for (int row = 0; row < 7; ++row)
            for (int col = 0; col < 5; ++col)
              if (g[row] & (16 >> col))
                for (int dy = 0; dy < s; ++dy)
                  for (int dx = 0; dx < s; ++dx) blend(x + (i * 6 + col) * s + dx, top + row * s + dy, p.c, 1.0);
        }
      }
    }
    return px;
  }

  /// The raster as a PNG file's bytes.
  std::string png() const { return encode_png(w_, h_, pixels()); }

 private:
  struct Op {
    enum Kind { Polyline, Disc, Rect, Text } kind;
    std::vector<std::pair<double, double>> pts;
    Rgb c;
    double w;  // line width, disc radius, rectangle outline width
    std::string text;
    Anchor anchor;
    int size;
  };
  static void check(double v, const char* what) {
    BPC_CHECK(std::isfinite(v) && std::abs(v) <= kMaxCoord, "canvas: ", what, " ", v, " is not finite or outside +-",
              kMaxCoord, " pixels");
  }
  static std::string hex(Rgb c) {
    char b[8];
    std::snprintf(b, sizeof b, "#%02x%02x%02x", c.r, c.g, c.b);
    return b;
  }
  int w_, h_;
  Rgb bg_;
  std::vector<Op> ops_;
};

/// Joint positions of a motion: [T * J] metres, frame-major (global, Y up).
struct Poses {
  int n_frames = 0, n_joints = 0;
  double fps = 20;
  std::vector<glm::dvec3> pos;
  const glm::dvec3& at(int t, int j) const { return pos[static_cast<size_t>(t) * n_joints + j]; }
};
/// The positions of a skeleton motion (skel::read_bvh_motion).
inline Poses poses_of(const skel::Motion& m) { return Poses{m.n_frames, m.n_joints, m.fps, m.positions}; }
/// The positions of a generated motion: `positions` [T, J * 3] (bpc::Motion::positions).
inline Poses poses_of(const Mat& positions, double fps) {
  BPC_CHECK(positions.rows() > 0 && positions.cols() > 0 && positions.cols() % 3 == 0,
            "render: joint positions must be [T, J * 3], got [", positions.rows(), ", ", positions.cols(), "]");
  Poses p{static_cast<int>(positions.rows()), static_cast<int>(positions.cols() / 3), fps, {}};
  p.pos.reserve(static_cast<size_t>(p.n_frames) * p.n_joints);
  for (int t = 0; t < p.n_frames; ++t)
    for (int j = 0; j < p.n_joints; ++j) p.pos.emplace_back(positions(t, 3 * j), positions(t, 3 * j + 1), positions(t, 3 * j + 2));
  return p;
}

/// Orthographic views: Side looks at the figure from its right (its initial forward direction points right),
/// Front looks at its face (its left is on the right of the picture).
enum class View { Side, Front };

/// The view of a name ("side", "front"); bpc::Error otherwise.
inline View view_from_string(const std::string& s) {
  if (s == "side") return View::Side;
  if (s == "front") return View::Front;
  fail("unknown view '", s, "' (use side or front)");
}

struct FilmstripOptions {
  int panels = 8;                  ///< frames shown, 1 .. 64 (at most the motion's frames), evenly spaced
  View view = View::Side;
  std::vector<int> highlight;      ///< joints whose bones (to their parent) are drawn in the highlight colour
  std::string title;               ///< drawn at the top left ("" = none)
  int panel_width = 140, panel_height = 230;  ///< pixels per frame, 32 .. 2048
};

/// The joints of body parts, aliases or groups (left_up, right_arm, legs, all, ...) of the skeleton; bpc::Error
/// naming an unknown part.
inline std::vector<int> part_joints(const skel::Skeleton& s, const std::vector<std::string>& names) {
  const phase::BodyParts bp = s.body_parts();
  std::set<int> joints;
  for (const auto& n : names)
    for (int part : bp.resolve(n)) {
      const auto it = s.part_joints.find(bp.parts()[part]);
      BPC_CHECK(it != s.part_joints.end(), "skeleton '", s.path, "': body part '", bp.parts()[part], "' has no joints");
      joints.insert(it->second.begin(), it->second.end());
    }
  return {joints.begin(), joints.end()};
}

/// The filmstrip of `m` (and `ghost` behind it, in grey, at the same times, placed relative to m's root).
inline Canvas filmstrip(const Poses& m, const skel::Skeleton& s, const FilmstripOptions& o, const Poses* ghost = nullptr) {
  const int J = s.n_joints();
  BPC_CHECK(m.n_frames >= 1 && m.n_joints == J && m.pos.size() == static_cast<size_t>(m.n_frames) * J,
            "render: the motion has ", m.n_joints, " joints and ", m.n_frames, " frames, the skeleton '", s.path, "' ",
            J, " joints");
  BPC_CHECK(!ghost || (ghost->n_frames >= 1 && ghost->n_joints == J &&
                       ghost->pos.size() == static_cast<size_t>(ghost->n_frames) * J),
            "render: the comparison motion has ", ghost ? ghost->n_joints : 0, " joints, the skeleton ", J);
  BPC_CHECK(o.panels >= 1 && o.panels <= 64, "render: panels ", o.panels, " is outside 1 .. 64");
  BPC_CHECK(o.panel_width >= 32 && o.panel_width <= 2048 && o.panel_height >= 32 && o.panel_height <= 2048,
            "render: panel size ", o.panel_width, " x ", o.panel_height, " is outside 32 .. 2048");
  BPC_CHECK(s.face_joints.size() == 4, "render: the skeleton has no face joints");
  for (int j : o.highlight) BPC_CHECK(j >= 0 && j < J, "render: highlight joint ", j, " is outside 0 .. ", J - 1);
  for (const auto& p : m.pos) BPC_CHECK(std::isfinite(p.x + p.y + p.z), "render: the motion has a non-finite position");
  if (ghost)
    for (const auto& p : ghost->pos) BPC_CHECK(std::isfinite(p.x + p.y + p.z), "render: the comparison motion has a non-finite position");

  // the horizontal screen axis: the initial forward (side view) or left (front view) direction
  const auto& fj = s.face_joints;  // r_hip, l_hip, r_shoulder, l_shoulder
  glm::dvec3 across = (m.at(0, fj[1]) - m.at(0, fj[0])) + (m.at(0, fj[3]) - m.at(0, fj[2]));
  across.y = 0;
  if (glm::length(across) < 1e-9) across = glm::dvec3(1, 0, 0);
  across = glm::normalize(across);
  const glm::dvec3 forward = glm::cross(across, glm::dvec3(0, 1, 0));
  const glm::dvec3 axis = o.view == View::Side ? forward : across;
  auto hx = [&](const glm::dvec3& p) { return glm::dot(p, axis); };

  const int n = std::min(o.panels, m.n_frames);
  std::vector<int> frames(n);
  for (int i = 0; i < n; ++i) frames[i] = n == 1 ? 0 : static_cast<int>(std::lround(i * (m.n_frames - 1.0) / (n - 1)));
  // extents over the shown frames: height (with the ground) and the half width around the root
  double ymin = 0, ymax = 0.5, half = 0.3;
  auto extent = [&](const Poses& q, int t, double root_h) {
    for (int j = 0; j < J; ++j) {
      const glm::dvec3& p = q.at(t, j);
      ymin = std::min(ymin, p.y), ymax = std::max(ymax, p.y), half = std::max(half, std::abs(hx(p) - root_h));
    }
  };
  for (int t : frames) {
    extent(m, t, hx(m.at(t, 0)));
    if (ghost) extent(*ghost, std::min(t, ghost->n_frames - 1), hx(m.at(t, 0)));
  }
  const double top = o.title.empty() ? 12 : 30, bottom = 26, side = 8;
  const double scale = std::min((o.panel_width - 2 * side) / (2 * half + 0.1), (o.panel_height - top - bottom) / (ymax - ymin + 0.15));
  Canvas c(o.panel_width * n, o.panel_height);
  if (!o.title.empty()) c.text(8, 17, o.title, {40, 40, 40}, 7);
  const double ground_y = top + (ymax + 0.1) * scale;  // screen y of world y = 0
  std::vector<bool> hl(J, false);
  for (int j : o.highlight) hl[j] = true;
  const Rgb dark{50, 50, 60}, left_c{120, 128, 150}, high{230, 110, 20}, high_left{240, 170, 110}, grey{200, 200, 200};
  for (int i = 0; i < n; ++i) {
    const int t = frames[i];
    const double cx = o.panel_width * (i + 0.5), root_h = hx(m.at(t, 0));
    const double x0 = o.panel_width * i, x1 = o.panel_width * (i + 1.0);
    if (i > 0) c.line(x0, top - 6, x0, o.panel_height - 4.0, {225, 225, 225}, 1);
    // ground line and ticks every 0.5 m of the world (they move backwards as the figure travels)
    c.line(x0 + 4, ground_y, x1 - 4, ground_y, {150, 150, 150}, 1.5);
    const double w0 = root_h - (cx - x0) / scale, w1 = root_h + (x1 - cx) / scale;
    for (double k = std::ceil(w0 / 0.5); k * 0.5 <= w1; k += 1) {
      const double x = cx + (k * 0.5 - root_h) * scale;
      if (x > x0 + 4 && x < x1 - 4) c.line(x, ground_y, x, ground_y + 5, {150, 150, 150}, 1.5);
    }
    auto project = [&](const glm::dvec3& p) { return std::make_pair(cx + (hx(p) - root_h) * scale, ground_y - p.y * scale); };
    auto figure = [&](const Poses& q, int tq, bool is_ghost) {
      const double lw = std::max(1.5, 0.028 * scale);
      // bones of the far side (left in the side view) first, so the near side is drawn over them
      for (int pass = 0; pass < 2; ++pass)
        for (int j = 1; j < J; ++j) {
          const bool left = s.names[j].size() > 2 && s.names[j].compare(s.names[j].size() - 2, 2, "_L") == 0;
          if ((pass == 0) != left) continue;
          const auto a = project(q.at(tq, s.parents[j])), b = project(q.at(tq, j));
          Rgb col = is_ghost ? grey : hl[j] ? (left && o.view == View::Side ? high_left : high) : (left ? left_c : dark);
          c.line(a.first, a.second, b.first, b.second, col, hl[j] && !is_ghost ? lw * 1.4 : lw);
        }
      const int head = s.find_joint("Head");
      if (head >= 0) {
        const auto h = project(q.at(tq, head));
        c.disc(h.first, h.second, std::max(3.0, 0.085 * scale), is_ghost ? grey : hl[head] ? high : dark);
      }
    };
    if (ghost) figure(*ghost, std::min(t, ghost->n_frames - 1), true);
    figure(m, t, false);
    c.text(cx, o.panel_height - 8.0, detail::num(t / m.fps) + " s", {90, 90, 90}, 7, Anchor::Middle);
  }
  return c;
}

/// One set of phase parameters to plot and its legend label.
struct PhaseSeries {
  std::string label;
  const phase::PhaseParams* params = nullptr;
};

struct PhasePlotOptions {
  std::vector<std::string> parts;  ///< row labels, one per body part (the params' n_parts)
  double fps = 20;
  std::string title;
  int cell_width = 250, cell_height = 78;  ///< pixels of one (part, parameter) plot, 60 .. 2048 / 30 .. 2048
};

/// Rows: body parts; columns: A, F (Hz), S (cycles) over time (s); every channel (channel 0 thick, others thin);
/// one colour per series (1 .. 4 series with the same parts and channels; their lengths may differ).
inline Canvas phase_plot(const std::vector<PhaseSeries>& series, const PhasePlotOptions& o) {
  BPC_CHECK(!series.empty() && series.size() <= 4, "phase plot: ", series.size(), " series (1 .. 4)");
  const phase::PhaseParams& p0 = *series[0].params;
  for (const auto& s : series) {
    BPC_CHECK(s.params, "phase plot: series '", s.label, "' has no parameters");
    s.params->validate();
    BPC_CHECK(s.params->A.allFinite() && s.params->F.allFinite() && s.params->S.allFinite(), "phase plot: series '",
              s.label, "' has a non-finite A, F or S");
    BPC_CHECK(s.params->n_parts == p0.n_parts && s.params->n_channels == p0.n_channels, "phase plot: series '", s.label,
              "' has ", s.params->n_parts, " parts x ", s.params->n_channels, " channels, '", series[0].label, "' ",
              p0.n_parts, " x ", p0.n_channels);
  }
  BPC_CHECK(static_cast<int>(o.parts.size()) == p0.n_parts, "phase plot: ", o.parts.size(), " part names for ", p0.n_parts,
            " parts");
  BPC_CHECK(o.fps > 0 && std::isfinite(o.fps), "phase plot: bad fps ", o.fps);
  BPC_CHECK(o.cell_width >= 60 && o.cell_width <= 2048 && o.cell_height >= 30 && o.cell_height <= 2048,
            "phase plot: cell size ", o.cell_width, " x ", o.cell_height, " is outside 60 .. 2048 x 30 .. 2048");
  const int P = p0.n_parts, K = p0.n_channels;
  const double left = 84, right = 12, head = 58, foot = 30, gap_x = 56, gap_y = 14;
  const int W = static_cast<int>(left + 3 * o.cell_width + 2 * gap_x + right);
  const int H = static_cast<int>(head + P * o.cell_height + (P - 1) * gap_y + foot);
  Canvas c(W, H);
  const Rgb ink{40, 40, 40}, soft{120, 120, 120}, frame{200, 200, 200};
  const Rgb colours[4] = {{40, 90, 200}, {230, 110, 20}, {30, 150, 70}, {150, 60, 170}};
  if (!o.title.empty()) c.text(8, 16, o.title, ink, 7);
  // legend: series colours, then the channel line widths
  double lx = 8;
  for (size_t s = 0; s < series.size(); ++s) {
    c.line(lx, 29, lx + 18, 29, colours[s], 3);
    c.text(lx + 24, 32, series[s].label, ink, 7);
    lx += 24 + 6.0 * series[s].label.size() + 22;
  }
  const std::string thin = K == 2 ? "1" : "1.." + std::to_string(K - 1);
  c.text(W - 8.0, 32, K > 1 ? "channel 0 thick, " + thin + " thin" : "one channel", soft, 7, Anchor::End);
  int t_max = 1;
  for (const auto& s : series) t_max = std::max(t_max, s.params->n_frames());
  const double dur = std::max(1.0, t_max - 1.0) / o.fps;
  const char* heads[3] = {"A", "F (Hz)", "S (cycles)"};
  for (int col = 0; col < 3; ++col) {
    const double cx0 = left + col * (o.cell_width + gap_x);
    c.text(cx0 + o.cell_width / 2.0, head - 6, heads[col], ink, 7, Anchor::Middle);
    for (int q = 0; q < P; ++q) {
      const double cy0 = head + q * (o.cell_height + gap_y);
      double lo = 1e300, hi = -1e300;
      for (const auto& s : series) {
        const Mat& M = col == 0 ? s.params->A : col == 1 ? s.params->F : s.params->S;
        for (int k = 0; k < K; ++k) {
          lo = std::min(lo, static_cast<double>(M.col(s.params->col(q, k)).minCoeff()));
          hi = std::max(hi, static_cast<double>(M.col(s.params->col(q, k)).maxCoeff()));
        }
      }
      BPC_CHECK(std::isfinite(lo) && std::isfinite(hi), "phase plot: non-finite ", heads[col], " of part '", o.parts[q], "'");
      if (hi - lo < 1e-6) lo -= std::max(0.05, std::abs(lo) * 0.1), hi += std::max(0.05, std::abs(hi) * 0.1);
      const double pad = (hi - lo) * 0.06;
      lo -= pad, hi += pad;
      c.rect(cx0, cy0, o.cell_width, o.cell_height, frame, 1);
      char b[32];
      std::snprintf(b, sizeof b, "%.3g", hi);
      c.text(cx0 - 4, cy0 + 9, b, soft, 7, Anchor::End);
      std::snprintf(b, sizeof b, "%.3g", lo);
      c.text(cx0 - 4, cy0 + o.cell_height, b, soft, 7, Anchor::End);
      if (col == 0) c.text(8, cy0 + o.cell_height / 2.0 + 4, o.parts[q], ink, 7);
      for (size_t s = 0; s < series.size(); ++s) {
        const phase::PhaseParams& ps = *series[s].params;
        const Mat& M = col == 0 ? ps.A : col == 1 ? ps.F : ps.S;
        for (int k = K - 1; k >= 0; --k) {
          std::vector<std::pair<double, double>> pts;
          pts.reserve(static_cast<size_t>(ps.n_frames()));
          for (int t = 0; t < ps.n_frames(); ++t)
            pts.emplace_back(cx0 + (t / o.fps) / dur * o.cell_width,
                             cy0 + (hi - M(t, ps.col(q, k))) / (hi - lo) * o.cell_height);
          if (pts.size() == 1) pts.push_back({pts[0].first + 1, pts[0].second});
          c.polyline(std::move(pts), colours[s], k == 0 ? 2.0 : 1.0);
        }
      }
    }
    const double by = head + P * (o.cell_height + gap_y) - gap_y;
    c.text(cx0, by + 14, "0", soft, 7, Anchor::Start);
    c.text(cx0 + o.cell_width, by + 14, detail::num(dur) + " s", soft, 7, Anchor::End);
  }
  return c;
}

}  // namespace render
}  // namespace bpc
