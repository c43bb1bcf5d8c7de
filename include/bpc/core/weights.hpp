// bpc/core/weights.hpp - named, shape-checked access to a component's tensors, and the one place where
// PyTorch weight layouts are converted to the layouts the kernels use.
#pragma once

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "bpc/core/error.hpp"
#include "bpc/core/npz.hpp"
#include "bpc/core/tensor.hpp"

namespace bpc {

/// Tensors of one component (an .npz whose keys are PyTorch state_dict names), with use tracking.
///
/// Every `take*` checks the name and shape and marks the tensor used; `finish()` then fails if some
/// tensors were never taken (unknown to the C++ model), so loading catches both missing and extra
/// weights. `scope("prefix.")` returns a view that prepends the prefix and shares the use tracking.
/// In shapes passed to `take`, -1 accepts any size for that dimension.
class WeightMap {
 public:
  /// An empty map (every take fails).
  WeightMap() : st_(std::make_shared<State>()) {}
  /// Wraps an already loaded archive.
  explicit WeightMap(NpzFile npz) : st_(std::make_shared<State>()) { st_->npz = std::move(npz); }
  /// Loads the .npz at `path`.
  static WeightMap load(const std::string& path) { return WeightMap(NpzFile::load(path)); }

  /// A map that invents every tensor it is asked for: uniform values in [-1/sqrt(n), 1/sqrt(n)] (n = the last
  /// dimension), deterministic in (seed, name). For benchmarks at sizes no trained file exists for; every
  /// dimension passed to take must then be known (no -1).
  static WeightMap synthetic(std::uint64_t seed) {
    WeightMap m;
    m.st_->npz = NpzFile::from_arrays({}, "<synthetic>");
    m.st_->synthetic = true;
    m.st_->seed = seed;
    return m;
  }

  /// The tensors a synthetic() map has invented so far (full names, stored PyTorch layout; empty for a loaded
  /// map): after building a component from it, every tensor that component has, e.g. to write them to an .npz.
  const std::map<std::string, NpyArray>& synthetic_tensors() const { return st_->made; }

  /// A view whose names are relative to `prefix` + names (e.g. w.scope("denoiser.").scope("norm.")).
  WeightMap scope(const std::string& prefix) const {
    WeightMap v(*this);
    v.prefix_ += prefix;
    return v;
  }
  /// The accumulated prefix of this view.
  const std::string& prefix() const { return prefix_; }
  /// The file the tensors came from.
  const std::string& label() const { return st_->npz.label(); }

  /// True when the tensor prefix()+name exists.
  bool has(const std::string& name) const { return st_->npz.has(prefix_ + name); }

  /// Shape of tensor prefix()+name (throws when missing; does not mark it used).
  const Shape& shape(const std::string& name) const { return find(name, nullptr).shape; }

  /// Returns tensor prefix()+name as float32 and marks it used. Throws bpc::Error naming the full name,
  /// the expected and the actual shape when they differ (-1 in `expected` matches any size).
  Tensor take(const std::string& name, const Shape& expected) {
    const NpyArray& a = find(name, &expected);
    bool ok = a.shape.size() == expected.size();
    for (size_t i = 0; ok && i < expected.size(); ++i) ok = expected[i] < 0 || expected[i] == a.shape[i];
    BPC_CHECK(ok, "weights '", label(), "': tensor '", prefix_ + name, "' has shape ", shape_str(a.shape),
              ", expected ", shape_str(expected));
    st_->used.insert(prefix_ + name);
    return a.tensor();
  }
  /// A 2-d tensor [rows, cols] as stored.
  Mat take_mat(const std::string& name, std::int64_t rows, std::int64_t cols) { return take(name, {rows, cols}).mat(); }
  /// A 1-d tensor [n].
  Vec take_vec(const std::string& name, std::int64_t n) { return take(name, {n}).vec(); }
  /// A PyTorch Linear weight stored [out, in], returned in kernel layout [in, out] (y = x * W).
  Mat take_linear(const std::string& name, std::int64_t out, std::int64_t in) {
    return take_mat(name, out, in).transpose();
  }
  /// A PyTorch Conv1d weight stored [out, in, k], returned in kernel layout [k * in, out] with row
  /// j * in + c holding w[:, c, j] (matches Conv1d's im2col of [T, C] inputs).
  Mat take_conv1d(const std::string& name, std::int64_t out, std::int64_t in, std::int64_t k) {
    const Tensor t = take(name, {out, in, k});
    Mat w(k * in, out);
    for (std::int64_t o = 0; o < out; ++o)
      for (std::int64_t c = 0; c < in; ++c)
        for (std::int64_t j = 0; j < k; ++j) w(j * in + c, o) = t.data[static_cast<size_t>((o * in + c) * k + j)];
    return w;
  }

  /// Names (full, over the whole file) never taken so far, sorted.
  std::vector<std::string> unused() const {
    std::vector<std::string> out;
    for (auto& kv : st_->npz.arrays())
      if (!st_->used.count(kv.first)) out.push_back(kv.first);
    return out;
  }
  /// Throws bpc::Error listing the unknown (never taken) tensors of the whole file, if any.
  void finish() const {
    const auto u = unused();
    if (u.empty()) return;
    std::string list;
    for (size_t i = 0; i < u.size() && i < 20; ++i) list += (i ? ", '" : "'") + u[i] + "'";
    if (u.size() > 20) list += ", ... (" + std::to_string(u.size() - 20) + " more)";
    fail("weights '", label(), "': ", u.size(), " unknown tensor(s) not used by the model: ", list);
  }
  /// Alias of finish().
  void check_all_used() const { finish(); }

 private:
  struct State {
    NpzFile npz;
    std::set<std::string> used;
    bool synthetic = false;
    std::uint64_t seed = 0;
    std::map<std::string, NpyArray> made;  // synthetic tensors
  };
  std::shared_ptr<State> st_;
  std::string prefix_;

  const NpyArray& find(const std::string& name, const Shape* expected) const {
    const std::string full = prefix_ + name;
    if (st_->synthetic && expected && !st_->made.count(full)) {
      std::uint64_t h = st_->seed * 0x9E3779B97F4A7C15ull + 1469598103934665603ull;
      for (unsigned char ch : full) h = (h ^ ch) * 1099511628211ull;
      const std::int64_t n = shape_numel(*expected);
      BPC_CHECK(n >= 0 && std::all_of(expected->begin(), expected->end(), [](std::int64_t v) { return v >= 0; }),
                "synthetic weights: tensor '", full, "' needs a fully known shape, got ", shape_str(*expected));
      const float bound = 1.0f / std::sqrt(static_cast<float>(expected->empty() ? 1 : std::max<std::int64_t>(1, expected->back())));
      std::vector<float> v(static_cast<size_t>(n));
      for (auto& x : v) {
        h += 0x9E3779B97F4A7C15ull;  // splitmix64
        std::uint64_t z = h;
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
        z ^= z >> 31;
        x = bound * (2.0f * static_cast<float>((z >> 40) * (1.0 / 16777216.0)) - 1.0f);
      }
      st_->made.emplace(full, make_f32_array(*expected, v));
    }
    if (st_->synthetic) {
      auto it = st_->made.find(full);
      BPC_CHECK(it != st_->made.end(), "synthetic weights: tensor '", full, "' was never created");
      return it->second;
    }
    if (!st_->npz.has(full))
      fail("weights '", label(), "': missing tensor '", full, "'",
           expected ? " (expected shape " + shape_str(*expected) + ")" : std::string());
    return st_->npz.at(full);
  }
};

}  // namespace bpc
