// tests/fuzz/fuzz_edit.cpp - libFuzzer target: the edit grammar (bpc/phase/edits.hpp): parse_edit on the input,
// and apply_edits + manifold for the edits that parse, on a small clip (4 frames: ranges and blends reach
// past both ends).
#include <cstddef>
#include <cstdint>
#include <string>

#include "bpc/phase/all.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const bpc::phase::PhaseParams params = [] {
    bpc::phase::PhaseParams p(4, 5, 2);
    for (Eigen::Index i = 0; i < p.A.size(); ++i) {
      p.A.data()[i] = 0.5f + 0.01f * static_cast<float>(i);
      p.F.data()[i] = 1.0f;
      p.S.data()[i] = 0.1f * static_cast<float>(i);
      p.B.data()[i] = 0.0f;
    }
    return p;
  }();
  try {
    const bpc::phase::PhaseEdit e = bpc::phase::parse_edit(std::string(reinterpret_cast<const char*>(data), size));
    const bpc::phase::PhaseParams r = bpc::phase::apply_edits(params, {e}, true);
    (void)bpc::phase::manifold(r, true);
    (void)bpc::phase::parse_edit(e.to_string());
  } catch (const bpc::Error&) {
  }
  return 0;
}
