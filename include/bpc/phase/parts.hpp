// bpc/phase/parts.hpp - the body parts of the phase model, their aliases and groups
// (tools/bpc_ref/phase.py: PARTS, ALIASES, resolve_part; data/skeleton.json: body_part_order,
// body_part_aliases, body_part_groups).
//
// Parts, in manifold order: left_up, right_up, left_low, right_low, trunk. Aliases: left_arm, right_arm,
// left_leg, right_leg. Groups: arms, legs, all. Every part name also resolves to itself.
#pragma once

#include <algorithm>
#include <map>
#include <string>
#include <vector>

#include "bpc/core/error.hpp"

namespace bpc {
namespace phase {

/// The body parts of a phase model and the names a user may give them.
class BodyParts {
 public:
  /// Builds a set of parts: `parts` in manifold order; `aliases` maps a name to one part; `groups` maps
  /// a name to several parts. Throws bpc::Error for duplicate names or references to unknown parts.
  BodyParts(std::vector<std::string> parts, const std::map<std::string, std::string>& aliases,
            const std::map<std::string, std::vector<std::string>>& groups)
      : parts_(std::move(parts)) {
    BPC_CHECK(!parts_.empty(), "body parts: empty part list");
    for (size_t i = 0; i < parts_.size(); ++i) {
      BPC_CHECK(!names_.count(parts_[i]), "body parts: duplicate part '", parts_[i], "'");
      names_[parts_[i]] = {static_cast<int>(i)};
    }
    for (const auto& [name, part] : aliases) {
      BPC_CHECK(!names_.count(name), "body parts: alias '", name, "' is already a name");
      names_[name] = {index_of_part(part, name)};
    }
    for (const auto& [name, list] : groups) {
      BPC_CHECK(!names_.count(name), "body parts: group '", name, "' is already a name");
      std::vector<int> idx;
      for (const auto& p : list) idx.push_back(index_of_part(p, name));
      names_[name] = idx;
    }
  }

  /// The standard five parts of phase.py / skeleton.json with their aliases and groups.
  static const BodyParts& standard() {
    static const BodyParts s({"left_up", "right_up", "left_low", "right_low", "trunk"},
                             {{"left_arm", "left_up"}, {"right_arm", "right_up"}, {"left_leg", "left_low"},
                              {"right_leg", "right_low"}},
                             {{"arms", {"left_up", "right_up"}},
                              {"legs", {"left_low", "right_low"}},
                              {"all", {"left_up", "right_up", "left_low", "right_low", "trunk"}}});
    return s;
  }

  /// Number of parts.
  int size() const { return static_cast<int>(parts_.size()); }
  /// Part names in manifold order.
  const std::vector<std::string>& parts() const { return parts_; }
  /// Name of part i.
  const std::string& name(int i) const {
    BPC_CHECK(i >= 0 && i < size(), "body part index ", i, " outside [0, ", size(), ")");
    return parts_[i];
  }
  /// True when `name` is a part, alias or group.
  bool known(const std::string& name) const { return names_.count(name) != 0; }
  /// Every accepted name (parts, aliases, groups), sorted.
  std::vector<std::string> known_names() const {
    std::vector<std::string> v;
    for (const auto& kv : names_) v.push_back(kv.first);
    return v;  // std::map keeps them sorted
  }
  /// Part, alias or group -> part indices (manifold order within a group as listed).
  /// Throws bpc::Error "unknown body part 'x' (known: all, arms, ...)" like phase.resolve_part.
  const std::vector<int>& resolve(const std::string& name) const {
    auto it = names_.find(name);
    if (it == names_.end()) {
      std::string known;
      for (const auto& kv : names_) known += (known.empty() ? "" : ", ") + kv.first;
      fail("unknown body part '", name, "' (known: ", known, ")");
    }
    return it->second;
  }

 private:
  int index_of_part(const std::string& part, const std::string& for_name) const {
    auto it = std::find(parts_.begin(), parts_.end(), part);
    BPC_CHECK(it != parts_.end(), "body parts: '", for_name, "' refers to unknown part '", part, "'");
    return static_cast<int>(it - parts_.begin());
  }

  std::vector<std::string> parts_;
  std::map<std::string, std::vector<int>> names_;
};

}  // namespace phase
}  // namespace bpc
