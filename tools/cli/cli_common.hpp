// tools/cli/cli_common.hpp - what the subcommands of the `bpc` program share (bpc_main.cpp, response.cpp):
// the usage-error type (exit status 2) and the parsers of numeric option values, which raise it.
#pragma once

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <system_error>

#include "bpc/pipeline.hpp"
#include "bpc/sampler/samplers.hpp"

namespace bpc_cli {

/// A usage error (exit status 2).
struct UsageError {
  std::string msg;
};

[[noreturn]] inline void usage_error(const std::string& msg) { throw UsageError{msg}; }

/// An integer option value in [lo, hi]; a UsageError naming `flag` otherwise.
inline long long parse_int(const std::string& flag, const std::string& v, long long lo, long long hi) {
  long long x = 0;
  const char* b = v.data();
  const char* e = v.data() + v.size();
  if (b != e && *b == '+') ++b;
  auto r = std::from_chars(b, e, x);
  if (v.empty() || r.ec != std::errc() || r.ptr != e) usage_error("bad number for " + flag + ": '" + v + "' (expected an integer)");
  if (x < lo || x > hi)
    usage_error(flag + " " + v + " is out of range [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return x;
}

/// A --seed value in [0, 2^64).
inline std::uint64_t parse_seed(const std::string& v) {
  std::uint64_t x = 0;
  auto r = std::from_chars(v.data(), v.data() + v.size(), x);
  if (v.empty() || r.ec != std::errc() || r.ptr != v.data() + v.size())
    usage_error("bad number for --seed: '" + v + "' (expected an integer in [0, 2^64))");
  return x;
}

/// A finite floating-point option value.
inline double parse_double(const std::string& flag, const std::string& v) {
  char* end = nullptr;
  const double x = std::strtod(v.c_str(), &end);
  if (v.empty() || end != v.c_str() + v.size() || !std::isfinite(x))
    usage_error("bad number for " + flag + ": '" + v + "' (expected a finite number)");
  return x;
}

/// Embeds `text` with `ctx` (bpc::Error when no word is known) and reports on stderr how it was read: one line
/// per mapped word ("bpc: mapped jog -> jogs") and a warning naming the unknown words.
inline bpc::Mat embed_reporting(bpc::Context& ctx, const std::string& text) {
  bpc::TextReading r;
  bpc::Mat e = ctx.embed(text, &r);
  for (const auto& m : r.mapped) std::fprintf(stderr, "bpc: mapped %s -> %s\n", m.first.c_str(), m.second.c_str());
  if (!r.unknown.empty()) {
    std::string list;
    for (const auto& w : r.unknown) list += (list.empty() ? "" : ", ") + w;
    std::fprintf(stderr, "warning: unknown words ignored as <unk>: %s\n", list.c_str());
  }
  return e;
}

/// A --sampler value (lcm, ddim, flow); an unknown name is a usage error.
inline bpc::SamplerKind parse_sampler(const std::string& v) {
  try {
    return bpc::sampler_kind_from_string(v);
  } catch (const bpc::Error& e) {
    usage_error(e.what());
  }
}

}  // namespace bpc_cli
