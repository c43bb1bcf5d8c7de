// bpc/phase/params.hpp - phase parameters (A, F, S, B per frame, part and channel) and the phase
// manifold of eq. 6 (tools/bpc_ref/phase.py: manifold).
//
// Layout. Each parameter is a Mat [T, parts * K]; column p * K + k holds part p (BodyParts order), channel k.
// A: amplitude, F: frequency (Hz), S: phase shift (cycles, not necessarily wrapped), B: offset.
// Manifold, per frame: for part p, channel k: [A cos(2 pi S), A sin(2 pi S)] at columns 2 (p K + k) + {0, 1},
// followed, when the model carries offsets, by the B of every (part, channel) in the same order:
// width 2 parts K (+ parts K).
#pragma once

#include <cmath>

#include "bpc/core/error.hpp"
#include "bpc/core/tensor.hpp"

namespace bpc {
namespace phase {

/// Phase parameters of one clip: A, F, S, B each [n_frames, n_parts * n_channels].
struct PhaseParams {
  int n_parts = 0;     ///< body parts (5)
  int n_channels = 0;  ///< phase channels per part (K, 2 in the paper)
  Mat A, F, S, B;      ///< [T, n_parts * n_channels], column p * K + k

  PhaseParams() = default;
  /// Zero-filled parameters of the given size. Throws bpc::Error for negative or zero sizes.
  PhaseParams(int n_frames, int parts, int channels) : n_parts(parts), n_channels(channels) {
    BPC_CHECK(n_frames > 0 && parts > 0 && channels > 0, "PhaseParams: sizes must be positive, got T ", n_frames,
              ", parts ", parts, ", K ", channels);
    A = F = S = B = Mat::Zero(n_frames, parts * channels);
  }

  /// Number of frames T.
  int n_frames() const { return static_cast<int>(A.rows()); }
  /// Column of (part, channel).
  int col(int part, int channel) const { return part * n_channels + channel; }

  /// Checks that the four matrices have the declared shape; throws bpc::Error naming the bad one.
  void validate() const {
    BPC_CHECK(n_parts > 0 && n_channels > 0, "PhaseParams: n_parts and n_channels must be positive");
    const Eigen::Index c = static_cast<Eigen::Index>(n_parts) * n_channels;
    BPC_CHECK(A.rows() > 0, "PhaseParams: no frames");
    const Mat* m[4] = {&A, &F, &S, &B};
    const char* names = "AFSB";
    for (int i = 0; i < 4; ++i)
      BPC_CHECK(m[i]->rows() == A.rows() && m[i]->cols() == c, "PhaseParams: ", names[i], " is [", m[i]->rows(), ", ",
                m[i]->cols(), "], expected [", A.rows(), ", ", c, "]");
  }
};

/// Width of the manifold of a model: 2 parts K, plus parts K with offsets.
inline int manifold_width(int n_parts, int n_channels, bool with_offset) {
  return n_parts * n_channels * (with_offset ? 3 : 2);
}

/// Phase manifold P [T, manifold_width] of eq. 6 evaluated per frame (layout in the file comment):
/// [A cos(2 pi S), A sin(2 pi S)] per (part, channel), then B per (part, channel) when with_offset.
/// Computed in float64 per element, stored as float32.
inline Mat manifold(const PhaseParams& p, bool with_offset) {
  p.validate();
  const int T = p.n_frames(), n = p.n_parts * p.n_channels;
  Mat m(T, manifold_width(p.n_parts, p.n_channels, with_offset));
  const double two_pi = 2 * 3.141592653589793;
  for (int t = 0; t < T; ++t) {
    for (int c = 0; c < n; ++c) {
      const double a = p.A(t, c), ang = two_pi * static_cast<double>(p.S(t, c));
      m(t, 2 * c) = static_cast<float>(a * std::cos(ang));
      m(t, 2 * c + 1) = static_cast<float>(a * std::sin(ang));
    }
    if (with_offset)
      for (int c = 0; c < n; ++c) m(t, 2 * n + c) = p.B(t, c);
  }
  return m;
}

}  // namespace phase
}  // namespace bpc
