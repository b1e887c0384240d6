#include "envs/environment.h"

#include <algorithm>
#include <array>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "base/status_macros.h"
#include "envs/gridworld_generator.h"

namespace erpo::envs {
namespace {

// Paper step caps (the result captions of the paper) and Gymnasium's own where it has one.
constexpr int kPaperFrozenLakeCap = 500;
constexpr int kPaperLongCap = 2000;       // CliffWalking, Taxi, Minigrid
constexpr int kGymTaxiCap = 200;          // Taxi-v3's TimeLimit
constexpr int kGridWorldCapPerSide = 20;  // 2000 for 100 x 100, the paper's horizon
constexpr double kPaperCliffGoal = 500.0;
constexpr double kPaperTaxiDelivery = 2500.0;
constexpr double kGymTaxiDelivery = 20.0;
constexpr double kTaxiIllegalAction = -10.0;
constexpr double kGymCliffPenalty = -100.0;

struct Delta {
  int dx;
  int dy;
};
// Moves by action id. Both orders go round the compass, so (a +- 1) mod 4 are a's
// perpendiculars, as Gymnasium's slip rule assumes.
constexpr std::array<Delta, 4> kFrozenLakeMoves = {{{-1, 0}, {0, 1}, {1, 0}, {0, -1}}};
constexpr std::array<Delta, 4> kCliffWalkingMoves = {{{0, -1}, {1, 0}, {0, 1}, {-1, 0}}};
constexpr std::array<Delta, 4> kMinigridDirections = {{{1, 0}, {0, 1}, {-1, 0}, {0, -1}}};

// Rewards and cap of a four-way grid family (FrozenLake, CliffWalking, GridWorld).
struct WalkerRules {
  std::array<Delta, 4> moves;
  bool slippery = false;
  double success_rate = 1.0;
  int max_steps = 0;
  RewardTerm step;
  RewardTerm goal;
  RewardTerm cliff;
};

// The moves actually made for an intended action, with their probabilities.
int SlipOutcomes(const WalkerRules& rules, int action, std::array<std::pair<int, double>, 3>* out) {
  if (!rules.slippery || rules.success_rate >= 1.0) {
    (*out)[0] = {action, 1.0};
    return 1;
  }
  const double side = (1.0 - rules.success_rate) / 2.0;
  (*out)[0] = {(action + 3) % 4, side};
  (*out)[1] = {action, rules.success_rate};
  (*out)[2] = {(action + 1) % 4, side};
  return 3;
}

absl::StatusOr<TabularMdp> BuildGridWalker(const GridMap& map, const WalkerRules& rules) {
  MdpBuilder builder(map.width * map.height, 4, rules.max_steps);
  const int reset_state = map.starts.front();
  for (int y = 0; y < map.height; ++y) {
    for (int x = 0; x < map.width; ++x) {
      const int s = map.index(x, y);
      if (map.cells[s] != Cell::kFloor) {
        builder.AddDeadState(s);
        continue;
      }
      for (int a = 0; a < 4; ++a) {
        std::array<std::pair<int, double>, 3> moves;
        const int n = SlipOutcomes(rules, a, &moves);
        for (int m = 0; m < n; ++m) {
          const auto [direction, probability] = moves[m];
          int nx = x + rules.moves[direction].dx;
          int ny = y + rules.moves[direction].dy;
          if (nx < 0 || ny < 0 || nx >= map.width || ny >= map.height ||
              map.at(nx, ny) == Cell::kWall) {
            nx = x;  // off the grid or into a wall: stay
            ny = y;
          }
          const int next = map.index(nx, ny);
          switch (map.cells[next]) {
            case Cell::kFloor:
            case Cell::kWall:
              builder.AddOutcome(s, a, probability, next, rules.step, false);
              break;
            case Cell::kHole:
              builder.AddOutcome(s, a, probability, next, rules.step, true);
              break;
            case Cell::kCliff:
              builder.AddOutcome(s, a, probability, reset_state, rules.cliff, false);
              break;
            case Cell::kGoal:
              builder.AddOutcome(s, a, probability, next, rules.goal, true);
              break;
          }
        }
      }
    }
  }
  for (const int start : map.starts) builder.AddStart(start, 1.0 / static_cast<double>(map.starts.size()));
  return std::move(builder).Build();
}

absl::StatusOr<TabularMdp> BuildMinigrid(const GridMap& map, int max_steps, RewardTerm goal) {
  MdpBuilder builder(map.width * map.height * 4, 3, max_steps);
  for (int y = 0; y < map.height; ++y) {
    for (int x = 0; x < map.width; ++x) {
      for (int dir = 0; dir < 4; ++dir) {
        const int s = MinigridState(x, y, dir, map.width);
        if (map.at(x, y) != Cell::kFloor) {
          builder.AddDeadState(s);
          continue;
        }
        builder.AddOutcome(s, minigrid_action::kTurnLeft, 1.0,
                           MinigridState(x, y, (dir + 3) % 4, map.width), RewardTerm{}, false);
        builder.AddOutcome(s, minigrid_action::kTurnRight, 1.0,
                           MinigridState(x, y, (dir + 1) % 4, map.width), RewardTerm{}, false);
        const int nx = x + kMinigridDirections[dir].dx;
        const int ny = y + kMinigridDirections[dir].dy;
        const bool inside = nx >= 0 && ny >= 0 && nx < map.width && ny < map.height;
        const Cell ahead = inside ? map.at(nx, ny) : Cell::kWall;
        const int forward = MinigridState(nx, ny, dir, map.width);
        switch (ahead) {
          case Cell::kWall:
          case Cell::kCliff:  // not in Minigrid maps; blocks like a wall
            builder.AddOutcome(s, minigrid_action::kForward, 1.0, s, RewardTerm{}, false);
            break;
          case Cell::kFloor:
            builder.AddOutcome(s, minigrid_action::kForward, 1.0, forward, RewardTerm{}, false);
            break;
          case Cell::kHole:  // lava: the episode ends without reward
            builder.AddOutcome(s, minigrid_action::kForward, 1.0, forward, RewardTerm{}, true);
            break;
          case Cell::kGoal:
            builder.AddOutcome(s, minigrid_action::kForward, 1.0, forward, goal, true);
            break;
        }
      }
    }
  }
  builder.AddStart(MinigridState(map.starts.front() % map.width, map.starts.front() / map.width,
                                 map.start_direction, map.width),
                   1.0);
  return std::move(builder).Build();
}

absl::StatusOr<TabularMdp> BuildTaxi(const TaxiMap& map, int max_steps, double delivery) {
  const int cells = map.rows * map.cols;
  MdpBuilder builder(cells * 5 * 4, 6, max_steps);
  const RewardTerm step{-1.0, 0.0};
  const RewardTerm illegal{kTaxiIllegalAction, 0.0};
  const RewardTerm delivered{delivery, 0.0};
  for (int r = 0; r < map.rows; ++r) {
    for (int c = 0; c < map.cols; ++c) {
      const int cell = r * map.cols + c;
      for (int passenger = 0; passenger < 5; ++passenger) {
        for (int destination = 0; destination < 4; ++destination) {
          const int s = TaxiState(r, c, passenger, destination, map.cols);
          if (passenger == destination) {  // delivered: only ever reached as the episode ends
            builder.AddDeadState(s);
            continue;
          }
          auto moved = [&](int nr, int nc) { return TaxiState(nr, nc, passenger, destination, map.cols); };
          const bool south_open = r + 1 < map.rows && !map.wall_south[cell];
          const bool north_open = r > 0 && !map.wall_south[cell - map.cols];
          const bool east_open = c + 1 < map.cols && !map.wall_east[cell];
          const bool west_open = c > 0 && !map.wall_east[cell - 1];
          builder.AddOutcome(s, taxi_action::kSouth, 1.0, south_open ? moved(r + 1, c) : s, step, false);
          builder.AddOutcome(s, taxi_action::kNorth, 1.0, north_open ? moved(r - 1, c) : s, step, false);
          builder.AddOutcome(s, taxi_action::kEast, 1.0, east_open ? moved(r, c + 1) : s, step, false);
          builder.AddOutcome(s, taxi_action::kWest, 1.0, west_open ? moved(r, c - 1) : s, step, false);
          if (passenger < 4 && map.depots[passenger] == cell) {
            builder.AddOutcome(s, taxi_action::kPickup, 1.0, TaxiState(r, c, 4, destination, map.cols),
                               step, false);
          } else {
            builder.AddOutcome(s, taxi_action::kPickup, 1.0, s, illegal, false);
          }
          const int* depot = std::find(map.depots.begin(), map.depots.end(), cell);
          if (passenger == 4 && map.depots[destination] == cell) {
            builder.AddOutcome(s, taxi_action::kDropoff, 1.0,
                               TaxiState(r, c, destination, destination, map.cols), delivered, true);
          } else if (passenger == 4 && depot != map.depots.end()) {
            // Dropped at another depot: the passenger waits there (Gymnasium).
            const int at = static_cast<int>(depot - map.depots.begin());
            builder.AddOutcome(s, taxi_action::kDropoff, 1.0, TaxiState(r, c, at, destination, map.cols),
                               step, false);
          } else {
            builder.AddOutcome(s, taxi_action::kDropoff, 1.0, s, illegal, false);
          }
        }
      }
    }
  }
  // Gymnasium's start: any taxi cell, passenger at a depot, destination another depot.
  constexpr int kStartsPerCell = 4 * 3;
  for (int cell = 0; cell < cells; ++cell) {
    for (int passenger = 0; passenger < 4; ++passenger) {
      for (int destination = 0; destination < 4; ++destination) {
        if (passenger == destination) continue;
        builder.AddStart(TaxiState(cell / map.cols, cell % map.cols, passenger, destination, map.cols),
                         1.0 / (cells * kStartsPerCell));
      }
    }
  }
  return std::move(builder).Build();
}

}  // namespace

MapRules MapRulesFor(Family family) {
  MapRules rules;
  rules.family_name = std::string(FamilyName(family));
  switch (family) {
    case Family::kFrozenLake:
      rules.dialect = MapDialect::kFrozenLake;
      rules.max_starts = 1'000'000;  // Gymnasium starts uniformly among the 'S' cells
      break;
    case Family::kCliffWalking:
      rules.allow_holes = false;
      rules.allow_cliffs = true;
      break;
    case Family::kMinigrid:
      rules.directional_start = true;
      break;
    case Family::kGridWorld:
      rules.max_starts = 1'000'000;
      break;
    case Family::kTaxi:  // Taxi maps have their own format (ParseTaxiMap).
    case Family::kTable:  // no map
      break;
  }
  return rules;
}

std::string Environment::MapText() const {
  if (const auto* taxi = std::get_if<TaxiMap>(&layout)) return PrintTaxiMap(*taxi);
  if (!HasMap()) return "";
  return PrintGridMap(std::get<GridMap>(layout), MapRulesFor(spec.family));
}

absl::StatusOr<Environment> BuildEnvironment(const EnvironmentSpec& spec) {
  Environment env;
  env.spec = spec;
  const bool paper = spec.reward == RewardScheme::kPaper;
  if (spec.family == Family::kTable) {
    if (spec.table == nullptr) return absl::InvalidArgumentError("a table environment needs its table file");
    ERPO_ASSIGN_OR_RETURN(env.mdp, CompileTable(*spec.table));
    env.layout = TableLayout{spec.table->state_names, spec.table->action_names};
    env.spec.max_steps = static_cast<int>(spec.table->max_steps);
    return env;
  }
  if (spec.family == Family::kTaxi) {
    ERPO_ASSIGN_OR_RETURN(TaxiMap map, ParseTaxiMap(spec.map_text, spec.map_first_line));
    const int cap = spec.max_steps.value_or(paper ? kPaperLongCap : kGymTaxiCap);
    ERPO_ASSIGN_OR_RETURN(env.mdp,
                          BuildTaxi(map, cap, paper ? kPaperTaxiDelivery : kGymTaxiDelivery));
    env.layout = std::move(map);
    env.spec.max_steps = cap;
    return env;
  }

  GridMap map;
  if (spec.family == Family::kGridWorld && spec.generator) {
    ERPO_ASSIGN_OR_RETURN(map, GenerateGridWorld(*spec.generator));
  } else {
    MapRules rules = MapRulesFor(spec.family);
    rules.first_line = spec.map_first_line;
    ERPO_ASSIGN_OR_RETURN(map, ParseGridMap(spec.map_text, rules));
  }
  const int cells = map.width * map.height;
  int cap = 0;
  switch (spec.family) {
    case Family::kFrozenLake: {
      // Gymnasium: gym.make("FrozenLake-v1", desc=rows), the usual way to run a custom map, caps
      // at 100 whatever the size (FrozenLake8x8-v1's 200 is `max_steps: 200`).
      cap = spec.max_steps.value_or(paper ? kPaperFrozenLakeCap : 100);
      WalkerRules rules{kFrozenLakeMoves, spec.slippery.value_or(true), spec.success_rate, cap,
                        RewardTerm{}, paper ? RewardTerm{double(cap), -1.0} : RewardTerm{1.0, 0.0},
                        RewardTerm{}};
      ERPO_ASSIGN_OR_RETURN(env.mdp, BuildGridWalker(map, rules));
      break;
    }
    case Family::kCliffWalking: {
      cap = spec.max_steps.value_or(kPaperLongCap);
      const RewardTerm step{-1.0, 0.0};
      WalkerRules rules{kCliffWalkingMoves, spec.slippery.value_or(false), spec.success_rate, cap,
                        step, paper ? RewardTerm{kPaperCliffGoal, 0.0} : step,
                        RewardTerm{spec.cliff_penalty.value_or(paper ? -1.0 : kGymCliffPenalty), 0}};
      ERPO_ASSIGN_OR_RETURN(env.mdp, BuildGridWalker(map, rules));
      break;
    }
    case Family::kGridWorld: {
      cap = spec.max_steps.value_or(kGridWorldCapPerSide * std::max(map.width, map.height));
      WalkerRules rules{kFrozenLakeMoves, spec.slippery.value_or(false), spec.success_rate, cap,
                        RewardTerm{},
                        paper ? RewardTerm{double(cap), -1.0} : RewardTerm{1.0, -0.9 / cap},
                        RewardTerm{}};
      ERPO_ASSIGN_OR_RETURN(env.mdp, BuildGridWalker(map, rules));
      break;
    }
    case Family::kMinigrid: {
      cap = spec.max_steps.value_or(paper ? kPaperLongCap : 4 * cells);
      ERPO_ASSIGN_OR_RETURN(
          env.mdp, BuildMinigrid(map, cap, paper ? RewardTerm{double(cap), -1.0}
                                                 : RewardTerm{1.0, -0.9 / cap}));
      break;
    }
    case Family::kTaxi:
    case Family::kTable:
      break;
  }
  env.spec.max_steps = cap;
  env.layout = std::move(map);
  return env;
}

}  // namespace erpo::envs
