// bpc/core/config.hpp - typed access to a model's config.json with errors that name the key path.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "bpc/core/error.hpp"
#include "bpc/core/io.hpp"

namespace bpc {

/// A JSON object plus its path ("config.json: denoiser") for error messages.
/// `cfg.at_int("d_model")` throws bpc::Error("config.json: denoiser.d_model: missing") etc.
class Config {
 public:
  Config() = default;
  /// Wraps a parsed JSON value; `where` names the source (file name) in messages.
  Config(nlohmann::json j, std::string where, std::string path = "")
      : j_(std::move(j)), where_(std::move(where)), path_(std::move(path)) {}

  /// Parses the JSON file at `path` (a regular file of at most kMaxJsonFileBytes).
  static Config load(const std::string& path) {
    return parse(read_regular_file(path, kMaxJsonFileBytes, "config '" + path + "'"), path);
  }
  /// Parses JSON text; `label` names it in messages.
  static Config parse(const std::string& text, const std::string& label = "<string>") {
    try {
      return Config(nlohmann::json::parse(text), label);
    } catch (const nlohmann::json::exception& e) {
      fail("config '", label, "': invalid JSON: ", e.what());
    }
  }

  /// True when this object has `key`.
  bool has(const std::string& key) const { return j_.is_object() && j_.contains(key); }
  /// The nested object `key` (errors when missing or not an object).
  Config sub(const std::string& key) const {
    const auto& v = get(key);
    BPC_CHECK(v.is_object(), where(key), ": expected an object, got ", v.type_name());
    return Config(v, where_, full(key));
  }
  /// Integer value of `key` (an unsigned value above 2^63 - 1 is an error, not a wrapped number).
  std::int64_t at_int(const std::string& key) const {
    const auto& v = get(key);
    BPC_CHECK(v.is_number_integer(), where(key), ": expected an integer, got ", v.dump());
    BPC_CHECK(!v.is_number_unsigned() || v.get<std::uint64_t>() <= std::uint64_t(std::numeric_limits<std::int64_t>::max()), where(key),
              ": integer ", v.dump(), " is too large");
    return v.get<std::int64_t>();
  }
  /// Integer value of `key` in [lo, hi], as an int (no truncating cast of a file's number).
  int at_int_in(const std::string& key, int lo, int hi) const {
    const std::int64_t v = at_int(key);
    BPC_CHECK(v >= lo && v <= hi, where(key), ": ", v, " is outside [", lo, ", ", hi, "]");
    return static_cast<int>(v);
  }
  /// at_int_in, or `fallback` when the key is absent.
  int int_in_or(const std::string& key, int fallback, int lo, int hi) const {
    return has(key) ? at_int_in(key, lo, hi) : fallback;
  }
  /// Number (integer or float) value of `key`.
  double at_float(const std::string& key) const {
    const auto& v = get(key);
    BPC_CHECK(v.is_number(), where(key), ": expected a number, got ", v.dump());
    return v.get<double>();
  }
  /// Boolean value of `key`.
  bool at_bool(const std::string& key) const {
    const auto& v = get(key);
    BPC_CHECK(v.is_boolean(), where(key), ": expected true/false, got ", v.dump());
    return v.get<bool>();
  }
  /// String value of `key`.
  std::string at_string(const std::string& key) const {
    const auto& v = get(key);
    BPC_CHECK(v.is_string(), where(key), ": expected a string, got ", v.dump());
    return v.get<std::string>();
  }
  /// Integer array value of `key`.
  std::vector<std::int64_t> at_ints(const std::string& key) const {
    const auto& v = get(key);
    BPC_CHECK(v.is_array(), where(key), ": expected an array of integers, got ", v.dump());
    std::vector<std::int64_t> out;
    for (const auto& e : v) {
      BPC_CHECK(e.is_number_integer() && !(e.is_number_unsigned() && e.get<std::uint64_t>() >> 63), where(key),
                ": expected an array of integers, got ", v.dump());
      out.push_back(e.get<std::int64_t>());
    }
    return out;
  }
  /// Value of `key` or `fallback` when the key is absent (type errors still throw).
  std::int64_t int_or(const std::string& key, std::int64_t fallback) const { return has(key) ? at_int(key) : fallback; }
  double float_or(const std::string& key, double fallback) const { return has(key) ? at_float(key) : fallback; }
  bool bool_or(const std::string& key, bool fallback) const { return has(key) ? at_bool(key) : fallback; }
  std::string string_or(const std::string& key, const std::string& fallback) const {
    return has(key) ? at_string(key) : fallback;
  }

  /// The raw JSON value.
  const nlohmann::json& json() const { return j_; }
  /// "file: a.b" of this object.
  std::string where() const { return "config '" + where_ + "'" + (path_.empty() ? "" : ": " + path_); }

 private:
  nlohmann::json j_;
  std::string where_, path_;

  std::string full(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }
  std::string where(const std::string& key) const { return "config '" + where_ + "': " + full(key); }
  const nlohmann::json& get(const std::string& key) const {
    BPC_CHECK(j_.is_object(), where(), ": expected an object");
    auto it = j_.find(key);
    BPC_CHECK(it != j_.end(), where(key), ": missing");
    return *it;
  }
};

}  // namespace bpc
