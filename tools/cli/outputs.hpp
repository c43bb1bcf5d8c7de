// tools/cli/outputs.hpp - the checks every output of `bpc generate` and `bpc batch` passes before anything is
// written (issue #12): its folder exists, it is not a directory, and it is none of the run's inputs (the model's
// own files, the control reference, the job file). The writing itself is bpc::AtomicFile (bpc/core/io.hpp).
#pragma once

#include <filesystem>
#include <string>
#include <system_error>
#include <vector>

#include "bpc/core/error.hpp"
#include "bpc/core/io.hpp"

namespace bpc_cli {

/// Every regular file in the model directory and its subfolders: inputs no output may replace.
inline std::vector<std::string> model_files(const std::string& dir) {
  namespace fs = std::filesystem;
  std::vector<std::string> out;
  std::error_code ec;
  for (fs::recursive_directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec))
    if (it->is_regular_file(ec)) out.push_back(it->path().string());
  return out;
}

/// Throws bpc::Error unless `out` (`what`: "--out", "job 3 'out'", ...) can be written without harm.
inline void check_output(const std::string& out, const std::vector<std::string>& inputs, const std::string& what) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path folder = fs::path(out).parent_path().empty() ? fs::path(".") : fs::path(out).parent_path();
  BPC_CHECK(fs::is_directory(folder, ec), what, " '", out, "': the folder '", folder.string(), "' does not exist");
  BPC_CHECK(!fs::is_directory(out, ec), what, " '", out, "' is a directory");
  for (const auto& in : inputs)
    BPC_CHECK(!bpc::same_file(out, in), "refusing to overwrite the input '", in, "' with the output '", out, "' (",
              what, ")");
}

}  // namespace bpc_cli
