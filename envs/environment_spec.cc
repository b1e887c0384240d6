#include "envs/environment_spec.h"

#include <cmath>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"

namespace erpo::envs {
namespace {

constexpr struct {
  Family family;
  absl::string_view name;
} kFamilies[] = {
    {Family::kFrozenLake, "frozenlake"}, {Family::kCliffWalking, "cliffwalking"},
    {Family::kTaxi, "taxi"},             {Family::kMinigrid, "minigrid"},
    {Family::kGridWorld, "gridworld"},   {Family::kTable, "table"},
};

// Limits on numeric fields, with the reason for each.
constexpr int kMaxStepCap = 1'000'000;        // keeps step counters and oracle horizons sane
constexpr int kMaxGridWorldSide = 4096;       // 16.7 M states at most
constexpr double kMaxDensity = 0.9;           // beyond this no start can reach a goal
constexpr double kMaxCliffPenalty = 1e6;

absl::Status LineError(int line, absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat("line ", line, ": ", what));
}

absl::StatusOr<bool> ParseBool(int line, absl::string_view key, absl::string_view value) {
  if (value == "true") return true;
  if (value == "false") return false;
  return LineError(line, absl::StrCat(key, " must be true or false; got '", value, "'"));
}

absl::StatusOr<double> ParseDouble(int line, absl::string_view key, absl::string_view value,
                                   double low, double high, bool low_open) {
  double x = 0;
  if (!absl::SimpleAtod(value, &x) || !std::isfinite(x) || x > high || x < low ||
      (low_open && x == low)) {
    return LineError(line, absl::StrCat(key, " must be a number in ", low_open ? "(" : "[", low,
                                        ", ", high, "]; got '", value, "'"));
  }
  return x;
}

absl::StatusOr<int64_t> ParseInt(int line, absl::string_view key, absl::string_view value,
                                 int64_t low, int64_t high) {
  int64_t x = 0;
  if (!absl::SimpleAtoi(value, &x) || x < low || x > high) {
    return LineError(line, absl::StrCat(key, " must be an integer in [", low, ", ", high,
                                        "]; got '", value, "'"));
  }
  return x;
}

GridWorldGenerator& Generator(EnvironmentSpec& spec) {
  if (!spec.generator) spec.generator.emplace();
  return *spec.generator;
}

}  // namespace

absl::string_view FamilyName(Family family) {
  for (const auto& f : kFamilies) {
    if (f.family == family) return f.name;
  }
  return "unknown";
}

absl::StatusOr<Family> ParseFamily(absl::string_view name) {
  for (const auto& f : kFamilies) {
    if (f.name == name) return f.family;
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown family '", name, "'; families: frozenlake, cliffwalking, taxi, minigrid, gridworld, table"));
}

absl::StatusOr<EnvironmentSpec> ParseEnvironmentSpec(absl::string_view text) {
  EnvironmentSpec spec;
  bool have_family = false;
  bool have_map = false;
  const std::vector<absl::string_view> lines = absl::StrSplit(text, '\n');
  size_t i = 0;
  for (; i < lines.size(); ++i) {
    const int line = static_cast<int>(i) + 1;
    absl::string_view content = lines[i];
    if (const size_t hash = content.find('#'); hash != absl::string_view::npos) {
      content = content.substr(0, hash);
    }
    content = absl::StripAsciiWhitespace(content);
    if (content.empty()) continue;
    if (content == "map:") {
      have_map = true;
      ++i;
      break;
    }
    const size_t colon = content.find(':');
    if (colon == absl::string_view::npos) {
      return LineError(line, absl::StrCat("expected 'key: value' or 'map:'; got '", content, "'"));
    }
    const absl::string_view key = absl::StripAsciiWhitespace(content.substr(0, colon));
    const absl::string_view value = absl::StripAsciiWhitespace(content.substr(colon + 1));
    if (key == "family") {
      auto family = ParseFamily(value);
      if (!family.ok()) return LineError(line, family.status().message());
      if (*family == Family::kTable) {
        return LineError(line, "family table is for table files (.npz, or Gymnasium's P as JSON; "
                               "docs/ENVIRONMENTS.md), not for a spec text");
      }
      spec.family = *family;
      have_family = true;
    } else if (key == "description") {
      spec.description = std::string(value);
    } else if (key == "base") {
      spec.base = std::string(value);
    } else if (key == "reward") {
      if (value == "paper") {
        spec.reward = RewardScheme::kPaper;
      } else if (value == "gymnasium") {
        spec.reward = RewardScheme::kGymnasium;
      } else {
        return LineError(line, absl::StrCat("reward must be paper or gymnasium; got '", value, "'"));
      }
    } else if (key == "max_steps") {
      auto v = ParseInt(line, key, value, 1, kMaxStepCap);
      if (!v.ok()) return v.status();
      spec.max_steps = static_cast<int>(*v);
    } else if (key == "slippery") {
      auto v = ParseBool(line, key, value);
      if (!v.ok()) return v.status();
      spec.slippery = *v;
    } else if (key == "success_rate") {
      auto v = ParseDouble(line, key, value, 0.0, 1.0, /*low_open=*/true);
      if (!v.ok()) return v.status();
      spec.success_rate = *v;
    } else if (key == "cliff_penalty") {
      auto v = ParseDouble(line, key, value, -kMaxCliffPenalty, 0.0, false);
      if (!v.ok()) return v.status();
      spec.cliff_penalty = *v;
    } else if (key == "width" || key == "height") {
      auto v = ParseInt(line, key, value, 2, kMaxGridWorldSide);
      if (!v.ok()) return v.status();
      (key == "width" ? Generator(spec).width : Generator(spec).height) = static_cast<int>(*v);
    } else if (key == "obstacle_density" || key == "shift_density") {
      auto v = ParseDouble(line, key, value, 0.0, kMaxDensity, false);
      if (!v.ok()) return v.status();
      (key == "obstacle_density" ? Generator(spec).obstacle_density
                                 : Generator(spec).shift_density) = *v;
    } else if (key == "starts" || key == "goals") {
      auto v = ParseInt(line, key, value, 1, 1'000'000);
      if (!v.ok()) return v.status();
      (key == "starts" ? Generator(spec).num_starts : Generator(spec).num_goals) =
          static_cast<int>(*v);
    } else if (key == "seed") {
      uint64_t seed = 0;
      if (!absl::SimpleAtoi(value, &seed)) {
        return LineError(line, absl::StrCat("seed must be an integer in [0, 2^64); got '", value, "'"));
      }
      Generator(spec).seed = seed;
    } else if (key == "variant") {
      if (value != "base" && value != "shifted") {
        return LineError(line, absl::StrCat("variant must be base or shifted; got '", value, "'"));
      }
      Generator(spec).shifted = value == "shifted";
    } else {
      return LineError(
          line, absl::StrCat("unknown key '", key,
                             "'; keys: family, description, base, reward, max_steps, slippery, "
                             "success_rate, cliff_penalty, width, height, obstacle_density, "
                             "shift_density, starts, goals, seed, variant, map"));
    }
  }
  if (!have_family) {
    return absl::InvalidArgumentError(
        "environment spec has no 'family:' line; families: frozenlake, cliffwalking, taxi, "
        "minigrid, gridworld (and table files: .npz or Gymnasium's P as JSON)");
  }
  if (have_map) {
    spec.map_first_line = static_cast<int>(i) + 1;
    std::string map;
    for (; i < lines.size(); ++i) {
      // The piece after the text's final '\n' is not a line; keeping it would add a blank line
      // to the map each time the spec is formatted and parsed again.
      if (i + 1 == lines.size() && lines[i].empty()) break;
      absl::StrAppend(&map, lines[i], "\n");
    }
    spec.map_text = std::move(map);
  }
  if (spec.generator && spec.family != Family::kGridWorld) {
    return absl::InvalidArgumentError(
        "width, height, densities, starts, goals, seed and variant are GridWorld generator keys; "
        "this spec's family is " + std::string(FamilyName(spec.family)));
  }
  if (spec.generator && have_map) {
    return absl::InvalidArgumentError("a GridWorld spec has either generator keys or a map, not both");
  }
  if (!have_map && !spec.generator) {
    return absl::InvalidArgumentError(
        spec.family == Family::kGridWorld
            ? "GridWorld spec needs a 'map:' section or generator keys (width, height, ...)"
            : "environment spec needs a 'map:' line followed by the map");
  }
  if (spec.cliff_penalty && spec.family != Family::kCliffWalking) {
    return absl::InvalidArgumentError("cliff_penalty applies to the cliffwalking family only");
  }
  if (spec.slippery && spec.family != Family::kFrozenLake &&
      spec.family != Family::kCliffWalking && spec.family != Family::kGridWorld) {
    return absl::InvalidArgumentError(
        "slippery applies to frozenlake, cliffwalking and gridworld only");
  }
  return spec;
}

std::string FormatEnvironmentSpec(const EnvironmentSpec& spec) {
  std::string out = absl::StrCat("family: ", FamilyName(spec.family), "\n");
  if (!spec.description.empty()) absl::StrAppend(&out, "description: ", spec.description, "\n");
  if (spec.family == Family::kTable) return out;
  if (!spec.base.empty()) absl::StrAppend(&out, "base: ", spec.base, "\n");
  if (spec.reward == RewardScheme::kGymnasium) absl::StrAppend(&out, "reward: gymnasium\n");
  if (spec.max_steps) absl::StrAppend(&out, "max_steps: ", *spec.max_steps, "\n");
  if (spec.slippery) absl::StrAppend(&out, "slippery: ", *spec.slippery ? "true" : "false", "\n");
  if (spec.success_rate != 1.0 / 3.0) {
    absl::StrAppend(&out, "success_rate: ", absl::StrFormat("%.17g", spec.success_rate), "\n");
  }
  if (spec.cliff_penalty) {
    absl::StrAppend(&out, "cliff_penalty: ", absl::StrFormat("%.17g", *spec.cliff_penalty), "\n");
  }
  if (spec.generator) {
    const GridWorldGenerator& g = *spec.generator;
    absl::StrAppend(&out, "width: ", g.width, "\nheight: ", g.height, "\n");
    absl::StrAppend(&out, "obstacle_density: ", absl::StrFormat("%.17g", g.obstacle_density), "\n");
    absl::StrAppend(&out, "shift_density: ", absl::StrFormat("%.17g", g.shift_density), "\n");
    absl::StrAppend(&out, "starts: ", g.num_starts, "\ngoals: ", g.num_goals, "\n");
    absl::StrAppend(&out, "seed: ", g.seed, "\nvariant: ", g.shifted ? "shifted" : "base", "\n");
  } else {
    absl::StrAppend(&out, "map:\n", spec.map_text);
    if (!spec.map_text.empty() && spec.map_text.back() != '\n') out.push_back('\n');
  }
  return out;
}

}  // namespace erpo::envs
