// tests/fuzz/fuzz_bvh.cpp - libFuzzer target: the BVH reader (bpc/skeleton/bvh.hpp) and, for the files that
// parse, the conversion to the feature skeleton and to features (what bpc_load_bvh_features runs).
#include <cstddef>
#include <cstdint>
#include <string>

#include "bpc/skeleton/all.hpp"

#ifndef BPC_DATA_DIR
#define BPC_DATA_DIR "data"
#endif

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const bpc::skel::Skeleton s = bpc::skel::Skeleton::load(BPC_DATA_DIR "/skeleton.json");
  try {
    const bpc::skel::Bvh b = bpc::skel::parse_bvh(std::string(reinterpret_cast<const char*>(data), size), "fuzz.bvh");
    const bpc::skel::Motion m = bpc::skel::bvh_to_motion(b, s);
    (void)bpc::skel::motion_to_features(m, s, true);
  } catch (const bpc::Error&) {
  }
  return 0;
}
