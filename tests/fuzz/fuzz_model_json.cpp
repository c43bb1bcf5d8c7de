// tests/fuzz/fuzz_model_json.cpp - libFuzzer target: the model directory loader (bpc::Model::load) with the
// input as model.json, in a scratch copy of data/test_model (the components' checksums stay valid, so inputs
// that keep them reach every component, schedule and sampling check). Any input must end in a loaded model
// or a bpc::Error.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "bpc/pipeline.hpp"

#ifndef BPC_DATA_DIR
#define BPC_DATA_DIR "data"
#endif

namespace fs = std::filesystem;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const fs::path dir = [] {
    const fs::path d = fs::temp_directory_path() / ("bpc_fuzz_model_" + std::to_string(::getpid()));
    fs::remove_all(d);
    fs::copy(BPC_DATA_DIR "/test_model", d, fs::copy_options::recursive);
    return d;
  }();
  std::ofstream(dir / "model.json", std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  try {
    const bpc::Model m = bpc::Model::load(dir.string());
    (void)m.components();
  } catch (const bpc::Error&) {
  }
  return 0;
}
