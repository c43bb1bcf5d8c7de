// bpc/phase/edits.hpp - user edits of the phase parameters and the edit-string parser
// (tools/bpc_ref/phase.py: edit_weights, apply_edits, parse_edit).
//
// Edits (each on one part, alias or group; one channel or all):
//   A: A *= 1 + w (value - 1)                         (amplitude scale)
//   F: F *= scale, scale = 1 + w (value - 1), and the phase is re-integrated so that its per-frame
//      advance is scaled: S'[0] = S[0], S'[t] = S'[t-1] + wrap(S[t] - S[t-1]) scale[t], wrap(x) = x - floor(x + 0.5)
//   S: S += w value                                    (shift, cycles)
//   B: B += w value                                    (offset; only for models whose manifold carries B)
// w is the per-frame weight of edit_weights: 1 in [start, end), linear ramps of `blend` frames outside each
// edge, 0 elsewhere. Edits apply in list order (an F edit re-integrates the S left by the edits before it).
//
// Edit strings: 'right_arm.A*=1.5', 'legs.F*=0.5', 'right_arm.S+=0.125', optional '.k' channel and
// '@start:end[:blend]' frame range: 'right_arm.A.0*=2@10:60:5'. A and F take '*=', S and B take '+='.
//
// Beyond phase.py (which accepts them), the C++ also refuses: non-finite values, negative blend, a blend above
// kMaxEditBlend frames, numbers too large for an int, scales (A, F) outside [0, kMaxEditScale], shifts (S, B)
// beyond +-kMaxEditShift, and edits whose result is not finite; every error is a bpc::Error naming the edit.
#pragma once

#include <cctype>
#include <cerrno>
#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "bpc/core/error.hpp"
#include "bpc/phase/params.hpp"
#include "bpc/phase/parts.hpp"

namespace bpc {
namespace phase {

/// Bounds of an edit: the ramp length (frames), the scale of A / F and the magnitude of an S / B shift.
constexpr int kMaxEditBlend = 1000000;
constexpr double kMaxEditScale = 1000.0;
constexpr double kMaxEditShift = 1000.0;

/// One edit of the phase parameters (the dict of phase.py's apply_edits / parse_edit).
struct PhaseEdit {
  std::string part;            ///< part, alias or group name ("right_arm", "legs", "all", ...)
  char kind = 'A';             ///< 'A', 'F', 'S' or 'B'
  std::optional<int> channel;  ///< one phase channel, or every channel when empty
  double value = 1.0;          ///< scale (A, F) or shift (S in cycles, B)
  std::optional<int> start;    ///< first frame of the range (empty: 0)
  std::optional<int> end;      ///< one past the last frame (empty: the clip length)
  int blend = 0;               ///< ramp length in frames outside each edge of the range

  /// The edit as an edit string (the value with the fewest significant digits, at most 17, that read back as
  /// the same double: 0.8, not 0.80000000000000004). parse_edit reads it back to the same edit whenever there
  /// is no range or the range has an end (an open end prints as "<end>").
  std::string to_string() const {
    std::ostringstream os;
    os << part << '.' << kind;
    if (channel) os << '.' << *channel;
    os << ((kind == 'A' || kind == 'F') ? "*=" : "+=") << shortest(value);
    if (start || end) {
      os << '@' << start.value_or(0) << ':';
      if (end) os << *end; else os << "<end>";
      if (blend) os << ':' << blend;
    }
    return os.str();
  }

 private:
  static std::string shortest(double v) {
    std::string out;
    for (int digits = 1; digits <= 17; ++digits) {
      std::ostringstream os;
      os.precision(digits);
      os << v;
      out = os.str();
      if (std::strtod(out.c_str(), nullptr) == v || !std::isfinite(v)) break;
    }
    return out;
  }
};

/// Per-frame weight of an edit over a clip of n_frames: 1 inside [start, end), 0 outside, linear ramps of
/// `blend` frames just outside each edge (weight 1 - i / (blend + 1) at distance i). Empty start / end mean
/// 0 / n_frames. Throws bpc::Error "edit frame range [s, e) is outside the clip of T frames" unless
/// 0 <= start < end <= n_frames, and for a blend outside [0, kMaxEditBlend].
inline std::vector<double> edit_weights(int n_frames, std::optional<int> start = std::nullopt,
                                        std::optional<int> end = std::nullopt, int blend = 0) {
  const int s = start.value_or(0), e = end.value_or(n_frames);
  BPC_CHECK(0 <= s && s < e && e <= n_frames, "edit frame range [", s, ", ", e, ") is outside the clip of ", n_frames,
            " frames");
  BPC_CHECK(blend >= 0, "edit blend must be >= 0 frames, got ", blend);
  BPC_CHECK(blend <= kMaxEditBlend, "edit blend must be at most ", kMaxEditBlend, " frames, got ", blend);
  std::vector<double> w(static_cast<size_t>(n_frames), 0.0);
  for (int t = s; t < e; ++t) w[t] = 1.0;
  // A ramp frame lies inside the clip only for i < n_frames: the loop stops there, and i counts in int64 so
  // that e - 1 + i cannot overflow.
  const std::int64_t ramp = std::min<std::int64_t>(blend, n_frames);
  for (std::int64_t i = 1; i <= ramp; ++i) {
    const double val = 1.0 - static_cast<double>(i) / (static_cast<double>(blend) + 1.0);
    if (s - i >= 0) w[static_cast<size_t>(s - i)] = val;
    if (e - 1 + i < n_frames) w[static_cast<size_t>(e - 1 + i)] = val;
  }
  return w;
}

namespace detail {
inline double wrap_cycles(double x) { return x - std::floor(x + 0.5); }

inline void check_edit(const PhaseParams& p, const PhaseEdit& e, bool with_offset, const BodyParts& parts) {
  if (e.kind == 'B' && !with_offset)
    fail("edit of the offset B: this model's phase manifold does not carry B");
  if (e.kind != 'A' && e.kind != 'F' && e.kind != 'S' && e.kind != 'B')
    fail("unknown phase parameter '", std::string(1, e.kind), "' (A, F, S or B)");
  BPC_CHECK(std::isfinite(e.value), "edit ", e.part, ".", e.kind, ": the value must be finite, got ", e.value);
  if (e.kind == 'A' || e.kind == 'F')
    BPC_CHECK(e.value >= 0 && e.value <= kMaxEditScale, "edit ", e.part, ".", e.kind, ": the scale must be in [0, ",
              kMaxEditScale, "], got ", e.value);
  else
    BPC_CHECK(std::abs(e.value) <= kMaxEditShift, "edit ", e.part, ".", e.kind, ": the shift must be in [-",
              kMaxEditShift, ", ", kMaxEditShift, "], got ", e.value);
  edit_weights(p.n_frames(), e.start, e.end, e.blend);  // range check
  if (e.channel && !(0 <= *e.channel && *e.channel < p.n_channels))
    fail("edit channel ", *e.channel, ": the model has ", p.n_channels, " phase channels per part");
  parts.resolve(e.part);
}
}  // namespace detail

/// Applies `edits` in order to a copy of `params` and returns it (phase.py apply_edits). `with_offset`
/// says whether the model's manifold carries B (a B edit on a model without it is an error). Every edit is
/// validated before any is applied; errors: B without offsets, unknown kind, non-finite value, scale or shift
/// out of bounds, frame range outside the clip, channel out of range, unknown part (bpc::Error with the message
/// of phase.py), and a result that is not finite (several large scales in a row).
/// Arithmetic in float64 on the float32 parameters.
inline PhaseParams apply_edits(const PhaseParams& params, const std::vector<PhaseEdit>& edits, bool with_offset,
                               const BodyParts& parts = BodyParts::standard()) {
  params.validate();
  BPC_CHECK(params.n_parts == parts.size(), "apply_edits: the parameters have ", params.n_parts,
            " parts but the body-part set has ", parts.size());
  for (const auto& e : edits) detail::check_edit(params, e, with_offset, parts);
  PhaseParams out = params;
  const int T = out.n_frames();
  std::vector<double> s(T);
  for (const auto& e : edits) {
    const std::vector<double> w = edit_weights(T, e.start, e.end, e.blend);
    const int k0 = e.channel ? *e.channel : 0, k1 = e.channel ? *e.channel + 1 : out.n_channels;
    for (int p : parts.resolve(e.part)) {
      for (int k = k0; k < k1; ++k) {
        const int c = out.col(p, k);
        switch (e.kind) {
          case 'A':
            for (int t = 0; t < T; ++t) out.A(t, c) = static_cast<float>(out.A(t, c) * (1 + w[t] * (e.value - 1)));
            break;
          case 'B':
            for (int t = 0; t < T; ++t) out.B(t, c) = static_cast<float>(out.B(t, c) + w[t] * e.value);
            break;
          case 'S':
            for (int t = 0; t < T; ++t) out.S(t, c) = static_cast<float>(out.S(t, c) + w[t] * e.value);
            break;
          default: {  // 'F'
            for (int t = 0; t < T; ++t) s[t] = out.S(t, c);
            double acc = 0.0;
            for (int t = 0; t < T; ++t) {
              const double scale = 1 + w[t] * (e.value - 1);
              out.F(t, c) = static_cast<float>(out.F(t, c) * scale);
              if (t > 0) {
                acc += detail::wrap_cycles(s[t] - s[t - 1]) * scale;
                out.S(t, c) = static_cast<float>(s[0] + acc);
              }
            }
          }
        }
      }
    }
  }
  BPC_CHECK(out.A.allFinite() && out.F.allFinite() && out.S.allFinite() && out.B.allFinite(),
            "phase edits: the edited parameters are not finite (the scales or shifts are too large)");
  return out;
}

namespace detail {
inline bool py_space(char c) {  // the ASCII characters Python's str.strip() removes
  return c == ' ' || (c >= '\t' && c <= '\r') || (c >= '\x1c' && c <= '\x1f');
}
inline std::string quote(const std::string& s) { return "'" + s + "'"; }
// Python float() grammar restricted to [-+0-9.eE]: [sign] (digits [. digits*] | . digits) [(e|E) [sign] digits]
inline bool py_float_syntax(const std::string& v) {
  size_t i = 0, n = v.size();
  if (i < n && (v[i] == '+' || v[i] == '-')) ++i;
  size_t d0 = i;
  while (i < n && std::isdigit(static_cast<unsigned char>(v[i]))) ++i;
  size_t int_digits = i - d0, frac_digits = 0;
  if (i < n && v[i] == '.') {
    ++i;
    size_t f0 = i;
    while (i < n && std::isdigit(static_cast<unsigned char>(v[i]))) ++i;
    frac_digits = i - f0;
  }
  if (int_digits + frac_digits == 0) return false;
  if (i < n && (v[i] == 'e' || v[i] == 'E')) {
    ++i;
    if (i < n && (v[i] == '+' || v[i] == '-')) ++i;
    size_t e0 = i;
    while (i < n && std::isdigit(static_cast<unsigned char>(v[i]))) ++i;
    if (i == e0) return false;
  }
  return i == n;
}
}  // namespace detail

/// Parses one edit string (grammar in the file comment; surrounding whitespace ignored), exactly as
/// phase.py parse_edit. Throws bpc::Error naming the text: "cannot parse edit '...' (expected e.g.
/// right_arm.A*=1.5 or legs.S+=0.125)", "edit '...': unknown body part 'x' (known: ...)", "edit '...': A and F are scaled (*=), S and B
/// are shifted (+=)", a malformed or non-finite number, or an integer too large. Channel and frame-range
/// bounds are checked by apply_edits (they depend on the model and the clip).
inline PhaseEdit parse_edit(const std::string& text, const BodyParts& parts = BodyParts::standard()) {
  size_t b = 0, e = text.size();
  while (b < e && detail::py_space(text[b])) ++b;
  while (e > b && detail::py_space(text[e - 1])) --e;
  const std::string s = text.substr(b, e - b);
  auto bad = [&]() {
    fail("cannot parse edit ", detail::quote(text), " (expected e.g. right_arm.A*=1.5 or legs.S+=0.125)");
  };
  size_t i = 0;
  const size_t n = s.size();
  auto digits = [&]() -> std::string {
    size_t j = i;
    while (i < n && s[i] >= '0' && s[i] <= '9') ++i;
    return s.substr(j, i - j);
  };
  size_t p0 = i;
  while (i < n && ((s[i] >= 'a' && s[i] <= 'z') || s[i] == '_')) ++i;
  if (i == p0) bad();
  PhaseEdit ed;
  ed.part = s.substr(p0, i - p0);
  if (i >= n || s[i] != '.') bad();
  ++i;
  if (i >= n || (s[i] != 'A' && s[i] != 'F' && s[i] != 'S' && s[i] != 'B')) bad();
  ed.kind = s[i++];
  std::string ch;
  if (i < n && s[i] == '.') {
    ++i;
    ch = digits();
    if (ch.empty()) bad();
  }
  if (i + 1 >= n || !((s[i] == '*' || s[i] == '+') && s[i + 1] == '=')) bad();
  const bool scale_op = s[i] == '*';
  i += 2;
  size_t v0 = i;
  while (i < n && (std::isdigit(static_cast<unsigned char>(s[i])) || s[i] == '-' || s[i] == '+' || s[i] == '.' ||
                   s[i] == 'e' || s[i] == 'E'))
    ++i;
  if (i == v0) bad();
  const std::string val = s.substr(v0, i - v0);
  std::string st, en, bl;
  if (i < n) {
    if (s[i] != '@') bad();
    ++i;
    st = digits();
    if (st.empty() || i >= n || s[i] != ':') bad();
    ++i;
    en = digits();
    if (en.empty()) bad();
    if (i < n) {
      if (s[i] != ':') bad();
      ++i;
      bl = digits();
      if (bl.empty()) bad();
    }
    if (i != n) bad();
  }
  if (!parts.known(ed.part)) {
    try {
      parts.resolve(ed.part);
    } catch (const Error& err) {
      fail("edit ", detail::quote(text), ": ", err.what());
    }
  }
  const bool af = ed.kind == 'A' || ed.kind == 'F';
  if (af != scale_op) fail("edit ", detail::quote(text), ": A and F are scaled (*=), S and B are shifted (+=)");
  if (!detail::py_float_syntax(val)) fail("edit ", detail::quote(text), ": bad number ", detail::quote(val));
  ed.value = std::strtod(val.c_str(), nullptr);
  if (!std::isfinite(ed.value)) fail("edit ", detail::quote(text), ": the value ", detail::quote(val), " is not finite");
  auto to_int = [&](const std::string& d) -> int {
    errno = 0;
    const long long v = std::strtoll(d.c_str(), nullptr, 10);
    if (errno == ERANGE || v > INT_MAX) fail("edit ", detail::quote(text), ": number ", d, " is too large");
    return static_cast<int>(v);
  };
  if (!ch.empty()) ed.channel = to_int(ch);
  if (!st.empty()) {
    ed.start = to_int(st);
    ed.end = to_int(en);
  }
  ed.blend = bl.empty() ? 0 : to_int(bl);
  if (ed.blend > kMaxEditBlend)
    fail("edit ", detail::quote(text), ": blend ", ed.blend, " is more than ", kMaxEditBlend, " frames");
  return ed;
}

/// Parses several edit strings (parse_edit on each, in order).
inline std::vector<PhaseEdit> parse_edits(const std::vector<std::string>& texts,
                                          const BodyParts& parts = BodyParts::standard()) {
  std::vector<PhaseEdit> v;
  v.reserve(texts.size());
  for (const auto& t : texts) v.push_back(parse_edit(t, parts));
  return v;
}

}  // namespace phase
}  // namespace bpc
