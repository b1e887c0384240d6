#include "client/render_map.h"

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <variant>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "base/status_macros.h"
#include "envs/tabular_mdp.h"

namespace erpo::client {
namespace {

// Compass direction (0 east, 1 south, 2 west, 3 north) of each move action.
constexpr std::array<int, 4> kFrozenLakeHeadings = {2, 1, 0, 3};    // Left, Down, Right, Up
constexpr std::array<int, 4> kCliffWalkingHeadings = {3, 0, 1, 2};  // Up, Right, Down, Left
constexpr std::array<int, 4> kTaxiHeadings = {1, 3, 0, 2};          // South, North, East, West

absl::Status CheckActions(const envs::TabularMdp& mdp, absl::Span<const int> actions) {
  if (static_cast<int64_t>(actions.size()) != mdp.num_states()) {
    return absl::InvalidArgumentError(absl::StrCat("greedy actions cover ", actions.size(),
                                                   " states; the environment has ",
                                                   mdp.num_states()));
  }
  for (size_t s = 0; s < actions.size(); ++s) {
    if (actions[s] < 0 || actions[s] >= mdp.num_actions()) {
      return absl::InvalidArgumentError(absl::StrCat("greedy action of state ", s, " is ",
                                                     actions[s], "; actions are 0..",
                                                     mdp.num_actions() - 1));
    }
  }
  return absl::OkStatus();
}

}  // namespace

std::optional<int> MinigridForwardHeading(absl::Span<const int> greedy_actions, int width, int x,
                                          int y, int facing) {
  int direction = facing;
  constexpr int kMaxTurns = 3;  // a fourth turn would only face a direction already tried
  for (int turns = 0; turns <= kMaxTurns; ++turns) {
    const int action =
        greedy_actions[static_cast<size_t>(envs::MinigridState(x, y, direction, width))];
    if (action == envs::minigrid_action::kForward) return direction;
    direction =
        action == envs::minigrid_action::kTurnLeft ? (direction + 3) % 4 : (direction + 1) % 4;
  }
  return std::nullopt;
}

std::optional<int> MinigridCellHeading(absl::Span<const int> greedy_actions, int width, int x,
                                       int y, std::optional<int> facing) {
  if (facing) return MinigridForwardHeading(greedy_actions, width, x, y, *facing);
  std::array<int, 4> votes{};
  for (int d = 0; d < 4; ++d) {
    if (auto heading = MinigridForwardHeading(greedy_actions, width, x, y, d)) {
      ++votes[static_cast<size_t>(*heading)];
    }
  }
  std::optional<int> best;
  for (int d = 0; d < 4; ++d) {
    if (votes[static_cast<size_t>(d)] > 0 &&
        (!best || votes[static_cast<size_t>(d)] > votes[static_cast<size_t>(*best)])) {
      best = d;
    }
  }
  return best;
}

std::optional<int> GridCellHeading(envs::Family family, const envs::GridMap& map,
                                   absl::Span<const int> greedy_actions, int x, int y,
                                   const RenderOptions& options) {
  if (family == envs::Family::kMinigrid) {
    return MinigridCellHeading(greedy_actions, map.width, x, y, options.minigrid_facing);
  }
  const auto& headings =
      family == envs::Family::kCliffWalking ? kCliffWalkingHeadings : kFrozenLakeHeadings;
  const int action = greedy_actions[static_cast<size_t>(map.index(x, y))];
  return headings[static_cast<size_t>(action)];
}

int TaxiCellAction(const envs::TaxiMap& map, absl::Span<const int> greedy_actions, int row, int col,
                   const RenderOptions& options) {
  const int state =
      envs::TaxiState(row, col, options.taxi_passenger, options.taxi_destination, map.cols);
  return greedy_actions[static_cast<size_t>(state)];
}

int TaxiMoveHeading(int action) { return kTaxiHeadings[static_cast<size_t>(action)]; }

absl::Status CheckRenderInput(const envs::Environment& env, absl::Span<const int> greedy_actions,
                              const RenderOptions& options) {
  ERPO_RETURN_IF_ERROR(CheckActions(env.mdp, greedy_actions));
  if (options.minigrid_facing && (*options.minigrid_facing < 0 || *options.minigrid_facing > 3)) {
    return absl::InvalidArgumentError(
        absl::StrCat("Minigrid facing ", *options.minigrid_facing, " is not a direction 0..3"));
  }
  if (std::holds_alternative<envs::TaxiMap>(env.layout)) {
    if (options.taxi_passenger < 0 || options.taxi_passenger > kPassengerInTaxi ||
        options.taxi_destination < 0 || options.taxi_destination > 3) {
      return absl::InvalidArgumentError("Taxi view: passenger must be 0..4 and destination 0..3");
    }
    if (options.taxi_passenger == options.taxi_destination) {
      return absl::InvalidArgumentError(
          absl::StrCat("Taxi view: the passenger waits at its destination ",
                       std::string(1, kTaxiDepotLetters[options.taxi_destination]),
                       " (already delivered); choose another destination"));
    }
  }
  return absl::OkStatus();
}

}  // namespace erpo::client
