// tests/fuzz/fuzz_npz.cpp - libFuzzer target: the .npz archive reader and the .npy parser (bpc/core/npz.hpp).
// Any input must end in a clean parse or a bpc::Error; never a crash, an out-of-bounds access, a hang or a
// large allocation (the inflation budget bounds what an archive may inflate to).
#include <cstddef>
#include <cstdint>

#include "bpc/core/npz.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {  // the same bytes as an archive and as a standalone .npy
    const bpc::NpzFile z = bpc::NpzFile::from_buffer(data, size, "fuzz.npz", std::uint64_t(64) << 20);
    for (const auto& kv : z.arrays()) (void)kv.second.all_finite();
  } catch (const bpc::Error&) {
  }
  try {
    const bpc::NpyArray a = bpc::parse_npy(data, size, "fuzz.npy");
    (void)a.tensor();
  } catch (const bpc::Error&) {
  }
  return 0;
}
