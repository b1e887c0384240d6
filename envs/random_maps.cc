#include "envs/random_maps.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <string>
#include <variant>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/status_macros.h"
#include "envs/environment.h"
#include "envs/grid_map.h"
#include "envs/gridworld_generator.h"
#include "envs/random.h"

namespace erpo::envs {
namespace {

enum Stream : uint64_t { kFrozenLakeBoard = 1, kShiftTies = 2, kGridWorldRedraw = 3 };

// Cell draws GenerateFrozenLakeMap makes before giving up: about a second on this project's
// machines, and millions of boards at the sizes held-out evaluation uses (4 M at 8 x 8).
constexpr int64_t kMaxFrozenLakeDraws = int64_t{1} << 28;
// GenerateGridWorld fails when too few free cells reach a goal (a goal walled in, say); such a
// draw is replaced. A thousand failures in a row mean the parameters, not the luck, are at
// fault (a density near 0.9, or starts close to the number of cells).
constexpr int kMaxGridWorldDraws = 1000;
// Visit counts are ranked rounded to multiples of this, so floating-point rounding in the
// occupancy sums (1/3 + 1/3 against 2/3) does not decide which of two equally used cells is
// taken; the seed does.
constexpr double kVisitResolution = 1e-9;

absl::Status CheckSize(int size) {
  if (size < kMinRandomMapSize || size > kMaxRandomMapSize) {
    return absl::InvalidArgumentError(absl::StrCat("map size must be in [", kMinRandomMapSize, ", ",
                                                   kMaxRandomMapSize, "]; got ", size));
  }
  return absl::OkStatus();
}

// Whether the bottom-right cell can be reached from the top-left one through cells that are
// not holes, moving between orthogonal neighbours. `stack` and `seen` are scratch space.
bool CornersConnected(const std::vector<char>& board, int size, std::vector<int>& stack,
                      std::vector<char>& seen) {
  const int goal = size * size - 1;
  seen.assign(board.size(), 0);
  stack.assign(1, 0);
  seen[0] = 1;
  while (!stack.empty()) {
    const int cell = stack.back();
    stack.pop_back();
    if (cell == goal) return true;
    const int x = cell % size;
    const int y = cell / size;
    const std::array<int, 4> neighbours = {x > 0 ? cell - 1 : -1, x + 1 < size ? cell + 1 : -1,
                                           y > 0 ? cell - size : -1,
                                           y + 1 < size ? cell + size : -1};
    for (const int next : neighbours) {
      if (next < 0 || seen[next] || board[next] == 'H') continue;
      seen[next] = 1;
      stack.push_back(next);
    }
  }
  return false;
}

// Whether every start of `map` still has a path to a goal.
bool EveryStartReachesGoal(const GridMap& map) {
  const std::vector<bool> reaches = CellsReachingGoal(map);
  return std::all_of(map.starts.begin(), map.starts.end(),
                     [&](int start) { return reaches[start]; });
}

}  // namespace

absl::StatusOr<std::string> GenerateFrozenLakeMap(int size, double frozen_probability,
                                                  uint64_t seed) {
  ERPO_RETURN_IF_ERROR(CheckSize(size));
  if (!(frozen_probability > 0.0 && frozen_probability <= 1.0)) {  // NaN fails too
    return absl::InvalidArgumentError(
        absl::StrCat("frozen probability must be in (0, 1]; got ", frozen_probability));
  }
  const int cells = size * size;
  const int64_t max_boards = std::max<int64_t>(1, kMaxFrozenLakeDraws / cells);
  std::vector<char> board(cells);
  std::vector<int> stack;
  std::vector<char> seen;
  for (int64_t n = 0; n < max_boards; ++n) {
    CounterRng rng(StreamKey(seed, kFrozenLakeBoard, static_cast<uint64_t>(n)));
    for (char& cell : board) cell = rng.NextDouble() < frozen_probability ? 'F' : 'H';
    board.front() = 'S';
    board.back() = 'G';
    if (!CornersConnected(board, size, stack, seen)) continue;
    std::string text;
    text.reserve(static_cast<size_t>(cells) + static_cast<size_t>(size));
    for (int y = 0; y < size; ++y) {
      text.append(board.data() + static_cast<ptrdiff_t>(y) * size, static_cast<size_t>(size));
      text.push_back('\n');
    }
    return text;
  }
  return absl::ResourceExhaustedError(absl::StrFormat(
      "no %dx%d FrozenLake board with a path from S to G in %d tries at frozen probability %g; "
      "raise the probability (large boards need about 0.6 or more)",
      size, size, max_boards, frozen_probability));
}

absl::StatusOr<EnvironmentSpec> RandomFrozenLakeSpec(const RandomFrozenLakeOptions& options) {
  EnvironmentSpec spec;
  spec.family = Family::kFrozenLake;
  ERPO_ASSIGN_OR_RETURN(
      spec.map_text, GenerateFrozenLakeMap(options.size, options.frozen_probability, options.seed));
  spec.description = absl::StrFormat(
      "random %dx%d lake, frozen probability %g, seed %d (Gymnasium's generate_random_map rules)",
      options.size, options.size, options.frozen_probability, options.seed);
  spec.slippery = true;
  return spec;
}

absl::StatusOr<EnvironmentSpec> RandomGridWorldSpec(const RandomGridWorldOptions& options) {
  ERPO_RETURN_IF_ERROR(CheckSize(options.size));
  // The spec parser's limit on generator densities: denser grids leave no start a goal.
  constexpr double kMaxObstacleDensity = 0.9;
  if (!(options.obstacle_density >= 0.0 && options.obstacle_density <= kMaxObstacleDensity)) {
    return absl::InvalidArgumentError(absl::StrCat("obstacle density must be in [0, ",
                                                   kMaxObstacleDensity, "]; got ",
                                                   options.obstacle_density));
  }
  if (options.num_starts < 1 || options.num_goals < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("a GridWorld needs at least 1 start and 1 goal; got ", options.num_starts,
                     " starts and ", options.num_goals, " goals"));
  }
  const int cells = options.size * options.size;
  if (options.num_starts + options.num_goals > cells) {
    return absl::InvalidArgumentError(
        absl::StrCat("a ", options.size, "x", options.size, " GridWorld has ", cells, " cells; ",
                     options.num_starts, " starts and ", options.num_goals, " goals do not fit"));
  }
  GridWorldGenerator generator;
  generator.width = options.size;
  generator.height = options.size;
  generator.obstacle_density = options.obstacle_density;
  generator.shift_density = 0.0;
  generator.num_starts = options.num_starts;
  generator.num_goals = options.num_goals;
  generator.shifted = false;
  absl::StatusOr<GridMap> map;
  for (int n = 0; n < kMaxGridWorldDraws; ++n) {
    generator.seed = n == 0 ? options.seed : StreamKey(options.seed, kGridWorldRedraw, n);
    map = GenerateGridWorld(generator);
    if (map.ok()) break;
  }
  if (!map.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("no ", options.size, "x", options.size,
                                                   " GridWorld in ", kMaxGridWorldDraws,
                                                   " draws: ", map.status().message()));
  }

  EnvironmentSpec spec;
  spec.family = Family::kGridWorld;
  spec.map_text = PrintGridMap(*map, MapRulesFor(Family::kGridWorld));
  spec.description = absl::StrFormat(
      "random %dx%d grid, obstacle density %g, starts %d, goals %d, seed %d "
      "(envs/gridworld_generator.h, generator seed %d)",
      options.size, options.size, options.obstacle_density, options.num_starts, options.num_goals,
      options.seed, generator.seed);
  return spec;
}

absl::StatusOr<std::vector<double>> ExpectedVisits(const TabularMdp& mdp,
                                                   const std::vector<int>& actions) {
  const int states = mdp.num_states();
  if (static_cast<int>(actions.size()) != states) {
    return absl::InvalidArgumentError(
        absl::StrCat("policy has ", actions.size(), " states; the MDP has ", states));
  }
  for (const int a : actions) {
    if (a < 0 || a >= mdp.num_actions()) {
      return absl::InvalidArgumentError(
          absl::StrCat("action ", a, " out of range [0, ", mdp.num_actions(), ")"));
    }
  }
  std::vector<double> visits(states, 0.0);
  std::vector<double> now(states, 0.0);
  std::vector<double> next(states, 0.0);
  for (size_t i = 0; i < mdp.start_states().size(); ++i) {
    now[mdp.start_states()[i]] += mdp.start_probabilities()[i];
  }
  const Transition* transitions = mdp.transitions().data();
  for (int t = 0; t < mdp.max_steps(); ++t) {
    bool any = false;
    for (int s = 0; s < states; ++s) {
      const double mass = now[s];
      if (mass == 0.0 || !mdp.is_live(s)) continue;
      any = true;
      visits[s] += mass;
      const int pair = s * mdp.num_actions() + actions[s];
      for (uint32_t o = mdp.outcome_begin(pair); o < mdp.outcome_end(pair); ++o) {
        if (!transitions[o].terminal) next[transitions[o].next_state] += mass * mdp.probability(o);
      }
    }
    if (!any) break;  // every episode has ended
    std::swap(now, next);
    std::fill(next.begin(), next.end(), 0.0);
  }
  return visits;
}

absl::StatusOr<ShiftedSpec> MakeShiftedSpec(const EnvironmentSpec& base,
                                            const ShiftOptions& options) {
  if (base.family != Family::kFrozenLake && base.family != Family::kGridWorld) {
    return absl::InvalidArgumentError(absl::StrCat(
        "the shift maker takes frozenlake or gridworld; got ", FamilyName(base.family)));
  }
  if (options.new_obstacles < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("the number of new holes must be at least 1; got ", options.new_obstacles));
  }
  if (options.base_name.empty() || options.base_name.find_first_of("#\r\n") != std::string::npos) {
    return absl::InvalidArgumentError(absl::StrCat(
        "the shifted spec's base name must be non-empty without '#' or line breaks (it is a "
        "'base:' line of the spec text); got '",
        options.base_name, "'"));
  }
  ERPO_ASSIGN_OR_RETURN(const Environment env, BuildEnvironment(base));
  const GridMap& map = std::get<GridMap>(env.layout);

  ShiftedSpec result;
  ERPO_ASSIGN_OR_RETURN(result.base_optimum, SolveOptimal(env.mdp, options.oracle));
  ERPO_ASSIGN_OR_RETURN(result.base_visits,
                        ExpectedVisits(env.mdp, result.base_optimum.greedy_actions));

  // FrozenLake and GridWorld states are cells (y * width + x), so visits index cells too.
  struct Candidate {
    int64_t visits;  // in units of kVisitResolution
    uint64_t tie;
    int cell;
  };
  std::vector<Candidate> candidates;
  std::vector<bool> is_start(map.cells.size(), false);
  for (const int s : map.starts) is_start[s] = true;
  for (int cell = 0; cell < static_cast<int>(map.cells.size()); ++cell) {
    const double v = result.base_visits[cell];
    if (v <= 0.0 || map.cells[cell] != Cell::kFloor || is_start[cell]) continue;
    candidates.push_back(
        {std::llround(v / kVisitResolution),
         CounterRng(StreamKey(options.seed, kShiftTies), static_cast<uint64_t>(cell)).NextU64(),
         cell});
  }
  std::sort(candidates.begin(), candidates.end(), [](const Candidate& a, const Candidate& b) {
    if (a.visits != b.visits) return a.visits > b.visits;
    if (a.tie != b.tie) return a.tie < b.tie;
    return a.cell < b.cell;
  });

  const Cell obstacle = base.family == Family::kFrozenLake ? Cell::kHole : Cell::kWall;
  GridMap shifted = map;
  int cut_offs = 0;
  for (const Candidate& c : candidates) {
    if (static_cast<int>(result.new_obstacle_cells.size()) == options.new_obstacles) break;
    shifted.cells[c.cell] = obstacle;
    if (EveryStartReachesGoal(shifted)) {
      result.new_obstacle_cells.push_back(c.cell);
    } else {
      shifted.cells[c.cell] = Cell::kFloor;
      ++cut_offs;
    }
  }
  const char* what = base.family == Family::kFrozenLake ? "holes" : "walls";
  if (static_cast<int>(result.new_obstacle_cells.size()) < options.new_obstacles) {
    return absl::FailedPreconditionError(
        absl::StrCat("only ", result.new_obstacle_cells.size(), " of ", options.new_obstacles,
                     " new ", what, " fit: the base optimum visits ", candidates.size(),
                     " cells that are not starts or goals, and ", cut_offs,
                     " of them would cut a start off from the goal"));
  }

  result.spec = base;
  result.spec.generator.reset();
  result.spec.map_text = PrintGridMap(shifted, MapRulesFor(base.family));
  result.spec.map_first_line = 1;
  result.spec.base = options.base_name;
  const char* one = base.family == Family::kFrozenLake ? "hole" : "wall";
  result.spec.description = absl::StrCat(
      base.description.empty() ? std::string(FamilyName(base.family)) : base.description,
      "; shifted: ", options.new_obstacles, " new ", options.new_obstacles == 1 ? one : what,
      " on the cells the base optimum visits most (ties by seed ", options.seed, ")");
  return result;
}

}  // namespace erpo::envs
