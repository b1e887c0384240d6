#include "experiments/baselines/planners.h"

#include <algorithm>
#include <array>
#include <cstdlib>
#include <functional>
#include <limits>
#include <queue>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "base/status_macros.h"

namespace erpo::baselines {
namespace {

using envs::Cell;
using envs::GridMap;
using envs::TaxiMap;

// A successor in a search: the action taken and the search state reached.
struct Successor {
  int action = 0;
  int state = 0;
};
// The most successors any family has (Taxi's six actions).
constexpr int kMaxSuccessors = 6;
using SuccessorList = std::array<Successor, kMaxSuccessors>;

struct Delta {
  int dx;
  int dy;
};
// Moves by action id, restated from Gymnasium's action tables (docs/ENVIRONMENTS.md).
constexpr std::array<Delta, 4> kFrozenLakeMoves = {{{-1, 0}, {0, 1}, {1, 0}, {0, -1}}};  // L D R U
constexpr std::array<Delta, 4> kCliffWalkingMoves = {
    {{0, -1}, {1, 0}, {0, 1}, {-1, 0}}};  // U R D L
constexpr std::array<Delta, 4> kMinigridDirections = {
    {{1, 0}, {0, 1}, {-1, 0}, {0, -1}}};  // E S W N

int ManhattanToNearest(int x, int y, const std::vector<std::pair<int, int>>& goals) {
  int best = std::numeric_limits<int>::max();
  for (const auto& [gx, gy] : goals) best = std::min(best, std::abs(gx - x) + std::abs(gy - y));
  return best;
}

std::vector<std::pair<int, int>> GoalCells(const GridMap& map) {
  std::vector<std::pair<int, int>> goals;
  for (int y = 0; y < map.height; ++y) {
    for (int x = 0; x < map.width; ++x) {
      if (map.at(x, y) == Cell::kGoal) goals.emplace_back(x, y);
    }
  }
  return goals;
}

// FrozenLake, CliffWalking, GridWorld: search state = cell index = MDP state.
class WalkerDomain {
 public:
  WalkerDomain(const GridMap& map, const std::array<Delta, 4>& moves)
      : map_(map), moves_(moves), goals_(GoalCells(map)) {}

  int num_states() const { return map_.width * map_.height; }
  bool IsGoal(int s) const { return map_.cells[s] == Cell::kGoal; }
  int Heuristic(int s) const { return ManhattanToNearest(s % map_.width, s / map_.width, goals_); }
  int Successors(int s, SuccessorList& out) const {
    const int x = s % map_.width;
    const int y = s / map_.width;
    int n = 0;
    for (int a = 0; a < 4; ++a) {
      const int nx = x + moves_[a].dx;
      const int ny = y + moves_[a].dy;
      if (nx < 0 || ny < 0 || nx >= map_.width || ny >= map_.height) continue;  // no-op
      const Cell cell = map_.at(nx, ny);
      if (cell != Cell::kFloor && cell != Cell::kGoal) continue;  // wall, hole, cliff
      out[n++] = {a, map_.index(nx, ny)};
    }
    return n;
  }

 private:
  const GridMap& map_;
  std::array<Delta, 4> moves_;
  std::vector<std::pair<int, int>> goals_;
};

// Minigrid: search state = MDP state (y * width + x) * 4 + direction.
class MinigridDomain {
 public:
  explicit MinigridDomain(const GridMap& map) : map_(map), goals_(GoalCells(map)) {}

  int num_states() const { return map_.width * map_.height * 4; }
  bool IsGoal(int s) const { return map_.cells[s / 4] == Cell::kGoal; }
  int Heuristic(int s) const {
    const int cell = s / 4;
    return ManhattanToNearest(cell % map_.width, cell / map_.width, goals_);
  }
  int Successors(int s, SuccessorList& out) const {
    const int cell = s / 4;
    const int dir = s % 4;
    const int x = cell % map_.width;
    const int y = cell / map_.width;
    int n = 0;
    out[n++] = {envs::minigrid_action::kTurnLeft,
                envs::MinigridState(x, y, (dir + 3) % 4, map_.width)};
    out[n++] = {envs::minigrid_action::kTurnRight,
                envs::MinigridState(x, y, (dir + 1) % 4, map_.width)};
    const int nx = x + kMinigridDirections[dir].dx;
    const int ny = y + kMinigridDirections[dir].dy;
    if (nx >= 0 && ny >= 0 && nx < map_.width && ny < map_.height) {
      const Cell ahead = map_.at(nx, ny);
      if (ahead == Cell::kFloor || ahead == Cell::kGoal) {
        out[n++] = {envs::minigrid_action::kForward, envs::MinigridState(nx, ny, dir, map_.width)};
      }
    }
    return n;
  }

 private:
  const GridMap& map_;
  std::vector<std::pair<int, int>> goals_;
};

// Taxi: search state = Gymnasium's state id; the goal states are the delivered ones
// (passenger == destination), reached only by the drop-off at the destination.
class TaxiDomain {
 public:
  explicit TaxiDomain(const TaxiMap& map) : map_(map) {}

  int num_states() const { return map_.rows * map_.cols * 20; }
  bool IsGoal(int s) const { return Passenger(s) == Destination(s); }
  int Heuristic(int s) const {
    const int cell = s / 20;
    const int passenger = Passenger(s);
    const int destination = map_.depots[Destination(s)];
    if (passenger == destination) return 0;
    if (passenger == 4) return Distance(cell, destination) + 1;  // drive, drop off
    const int depot = map_.depots[passenger];
    return Distance(cell, depot) + 1 + Distance(depot, destination) +
           1;  // drive, pick up, drive, drop off
  }
  int Successors(int s, SuccessorList& out) const {
    const int cell = s / 20;
    const int r = cell / map_.cols;
    const int c = cell % map_.cols;
    const int passenger = Passenger(s);
    const int destination = Destination(s);
    auto at = [&](int nr, int nc, int p) {
      return envs::TaxiState(nr, nc, p, destination, map_.cols);
    };
    int n = 0;
    if (r + 1 < map_.rows && !map_.wall_south[cell])
      out[n++] = {envs::taxi_action::kSouth, at(r + 1, c, passenger)};
    if (r > 0 && !map_.wall_south[cell - map_.cols])
      out[n++] = {envs::taxi_action::kNorth, at(r - 1, c, passenger)};
    if (c + 1 < map_.cols && !map_.wall_east[cell])
      out[n++] = {envs::taxi_action::kEast, at(r, c + 1, passenger)};
    if (c > 0 && !map_.wall_east[cell - 1])
      out[n++] = {envs::taxi_action::kWest, at(r, c - 1, passenger)};
    if (passenger < 4 && map_.depots[passenger] == cell) {
      out[n++] = {envs::taxi_action::kPickup, at(r, c, 4)};
    }
    if (passenger == 4) {
      const auto depot = std::find(map_.depots.begin(), map_.depots.end(), cell);
      // At the destination this delivers (a goal state); at another depot the passenger waits
      // there (a legal move, never part of a shortest plan).
      if (depot != map_.depots.end()) {
        out[n++] = {envs::taxi_action::kDropoff,
                    at(r, c, static_cast<int>(depot - map_.depots.begin()))};
      }
    }
    return n;
  }

 private:
  static int Passenger(int s) { return (s / 4) % 5; }
  static int Destination(int s) { return s % 4; }
  // Manhattan distance between two cells (walls ignored: admissible).
  int Distance(int a, int b) const {
    return std::abs(a / map_.cols - b / map_.cols) + std::abs(a % map_.cols - b % map_.cols);
  }

  const TaxiMap& map_;
};

// A* and IDA* over a domain, with scratch reused between searches. Thread-compatible.
template <typename Domain>
class Searcher {
 public:
  explicit Searcher(const Domain& domain)
      : domain_(domain),
        stamp_of_(static_cast<size_t>(domain.num_states()), 0),
        g_(static_cast<size_t>(domain.num_states()), 0),
        parent_(static_cast<size_t>(domain.num_states()), -1),
        parent_action_(static_cast<size_t>(domain.num_states()), 0),
        closed_(static_cast<size_t>(domain.num_states()), 0),
        on_path_(static_cast<size_t>(domain.num_states()), 0) {}

  absl::StatusOr<SinglePlan> Search(Planner planner, int start, const PlanOptions& options) {
    if (planner == Planner::kAStar) return AStar(start);
    return IdaStar(start, options.max_nodes_per_search);
  }

 private:
  struct HeapEntry {
    int f;
    int h;
    int64_t seq;  // insertion order: deterministic FIFO among equal (f, h)
    int state;
    int g;
    // Ordering for std::priority_queue (a max-heap): "a comes out after b".
    friend bool operator<(const HeapEntry& a, const HeapEntry& b) {
      if (a.f != b.f) return a.f > b.f;
      if (a.h != b.h) return a.h > b.h;  // among equal f, deeper first: fewer expansions
      return a.seq > b.seq;
    }
  };

  // Visits `s` in the current search (generation stamps spare clearing S entries per search).
  bool Seen(int s) const { return stamp_of_[s] == stamp_; }
  void Touch(int s, int g, int parent, int action) {
    stamp_of_[s] = stamp_;
    g_[s] = g;
    parent_[s] = parent;
    parent_action_[s] = static_cast<int8_t>(action);
    closed_[s] = 0;
  }
  void NextStamp() {
    if (++stamp_ == 0) {  // wrapped after 2^32 searches: clear once
      std::fill(stamp_of_.begin(), stamp_of_.end(), 0);
      stamp_ = 1;
    }
  }

  absl::StatusOr<SinglePlan> AStar(int start) {
    NextStamp();
    SinglePlan plan;
    heap_ = {};
    int64_t seq = 0;
    Touch(start, 0, -1, 0);
    heap_.push({domain_.Heuristic(start), domain_.Heuristic(start), seq++, start, 0});
    SuccessorList successors;
    while (!heap_.empty()) {
      const HeapEntry top = heap_.top();
      heap_.pop();
      const int s = top.state;
      if (closed_[s] || top.g != g_[s]) continue;  // stale entry
      closed_[s] = 1;
      if (domain_.IsGoal(s)) {
        plan.found = true;
        for (int at = s; parent_[at] >= 0; at = parent_[at])
          plan.actions.push_back(parent_action_[at]);
        std::reverse(plan.actions.begin(), plan.actions.end());
        return plan;
      }
      ++plan.nodes_expanded;
      const int n = domain_.Successors(s, successors);
      for (int i = 0; i < n; ++i) {
        const int next = successors[i].state;
        const int g = top.g + 1;
        if (Seen(next) && (closed_[next] || g_[next] <= g)) continue;
        Touch(next, g, s, successors[i].action);
        const int h = domain_.Heuristic(next);
        heap_.push({g + h, h, seq++, next, g});
      }
    }
    return plan;  // not found
  }

  // Depth-first contour search with an explicit stack; the current path is never revisited.
  absl::StatusOr<SinglePlan> IdaStar(int start, int64_t budget) {
    SinglePlan plan;
    int threshold = domain_.Heuristic(start);
    constexpr int kNone = std::numeric_limits<int>::max();
    while (true) {
      int next_threshold = kNone;
      stack_.clear();
      stack_.push_back(Frame{start, 0, 0, {}, -1, 0});
      on_path_[start] = 1;
      while (!stack_.empty()) {
        Frame& frame = stack_.back();
        if (frame.count < 0) {  // first visit
          const int f = frame.g + domain_.Heuristic(frame.state);
          if (f > threshold) {
            next_threshold = std::min(next_threshold, f);
            on_path_[frame.state] = 0;
            stack_.pop_back();
            continue;
          }
          if (domain_.IsGoal(frame.state)) {
            plan.found = true;
            for (size_t i = 1; i < stack_.size(); ++i) plan.actions.push_back(stack_[i].action);
            for (const Frame& on : stack_) on_path_[on.state] = 0;
            return plan;
          }
          if (++plan.nodes_expanded > budget) {
            for (const Frame& on : stack_) on_path_[on.state] = 0;
            return absl::ResourceExhaustedError(
                absl::StrCat("IDA* expanded more than max_nodes_per_search = ", budget,
                             " nodes planning from state ", start, " (f threshold ", threshold,
                             "); raise the budget or use A*"));
          }
          SuccessorList all;
          const int n = domain_.Successors(frame.state, all);
          frame.count = 0;
          for (int i = 0; i < n; ++i) {
            if (!on_path_[all[i].state]) frame.successors[frame.count++] = all[i];
          }
          // Most promising first (stable: ties keep action order), so the final contour
          // usually finds a goal without exhausting it.
          std::stable_sort(frame.successors.begin(), frame.successors.begin() + frame.count,
                           [&](const Successor& a, const Successor& b) {
                             return domain_.Heuristic(a.state) < domain_.Heuristic(b.state);
                           });
        }
        if (frame.next < frame.count) {
          const Successor child = frame.successors[frame.next++];
          const int g = frame.g + 1;
          on_path_[child.state] = 1;
          stack_.push_back(Frame{child.state, g, child.action, {}, -1, 0});  // invalidates `frame`
        } else {
          on_path_[frame.state] = 0;
          stack_.pop_back();
        }
      }
      if (next_threshold == kNone) return plan;  // the whole reachable space fits: no plan
      threshold = next_threshold;
    }
  }

  struct Frame {
    int state;
    int g;
    int action;  // the action that led here
    SuccessorList successors;
    int count;  // -1 before the first visit
    int next;
  };

  const Domain& domain_;
  std::vector<uint32_t> stamp_of_;
  uint32_t stamp_ = 0;
  std::vector<int32_t> g_;
  std::vector<int32_t> parent_;
  std::vector<int8_t> parent_action_;
  std::vector<uint8_t> closed_;
  std::priority_queue<HeapEntry> heap_;
  std::vector<uint8_t> on_path_;
  std::vector<Frame> stack_;
};

// Calls `body(domain)` with the environment's search domain.
template <typename Body>
auto WithDomain(const envs::Environment& env, Body&& body)
    -> decltype(body(std::declval<WalkerDomain&>())) {
  using envs::Family;
  const auto* grid = std::get_if<GridMap>(&env.layout);
  const auto* taxi = std::get_if<TaxiMap>(&env.layout);
  if (env.spec.family == Family::kTable) {
    return absl::InvalidArgumentError("the planners search a map; a table environment has none");
  }
  const bool shape_ok = env.spec.family == Family::kTaxi ? taxi != nullptr : grid != nullptr;
  if (!shape_ok)
    return absl::InvalidArgumentError("the environment's layout does not match its family");
  switch (env.spec.family) {
    case Family::kFrozenLake:
    case Family::kGridWorld: {
      WalkerDomain domain(*grid, kFrozenLakeMoves);
      return body(domain);
    }
    case Family::kCliffWalking: {
      WalkerDomain domain(*grid, kCliffWalkingMoves);
      return body(domain);
    }
    case Family::kMinigrid: {
      MinigridDomain domain(*grid);
      return body(domain);
    }
    case Family::kTaxi: {
      TaxiDomain domain(*taxi);
      return body(domain);
    }
    case Family::kTable:
      break;
  }
  return absl::InvalidArgumentError("unknown family");
}

template <typename Domain>
absl::Status CheckShape(const Domain& domain, const envs::TabularMdp& mdp) {
  if (domain.num_states() != mdp.num_states()) {
    return absl::InvalidArgumentError(absl::StrCat("the layout has ", domain.num_states(),
                                                   " search states but the MDP has ",
                                                   mdp.num_states()));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<SinglePlan> PlanFrom(const envs::Environment& env, Planner planner, int state,
                                    const PlanOptions& options) {
  if (state < 0 || state >= env.mdp.num_states()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "state ", state, " is out of range; the MDP has ", env.mdp.num_states(), " states"));
  }
  return WithDomain(env, [&](auto& domain) -> absl::StatusOr<SinglePlan> {
    ERPO_RETURN_IF_ERROR(CheckShape(domain, env.mdp));
    Searcher searcher(domain);
    return searcher.Search(planner, state, options);
  });
}

absl::StatusOr<PlanResult> PlanPolicy(const envs::Environment& env, Planner planner,
                                      const PlanOptions& options) {
  return WithDomain(env, [&](auto& domain) -> absl::StatusOr<PlanResult> {
    const envs::TabularMdp& mdp = env.mdp;
    ERPO_RETURN_IF_ERROR(CheckShape(domain, mdp));
    Searcher searcher(domain);
    PlanResult result;
    result.actions.assign(static_cast<size_t>(mdp.num_states()), 0);
    std::vector<uint8_t> queued(static_cast<size_t>(mdp.num_states()), 0);
    std::vector<int> queue;
    for (const int start : mdp.start_states()) {
      if (!queued[start]) {
        queued[start] = 1;
        queue.push_back(start);
      }
    }
    const int first_start = mdp.start_states().front();
    for (size_t head = 0; head < queue.size(); ++head) {
      const int s = queue[head];
      ERPO_ASSIGN_OR_RETURN(SinglePlan plan, searcher.Search(planner, s, options));
      ++result.searches;
      result.nodes_expanded += plan.nodes_expanded;
      if (s == first_start && plan.found)
        result.start_plan_length = static_cast<int>(plan.actions.size());
      if (!plan.found) ++result.unplannable_states;
      const int action = plan.actions.empty() ? 0 : plan.actions.front();
      result.actions[s] = action;
      for (const envs::Outcome& o : mdp.outcomes(s, action)) {
        if (o.terminal || !mdp.is_live(o.next_state) || queued[o.next_state]) continue;
        queued[o.next_state] = 1;
        queue.push_back(o.next_state);
      }
    }
    return result;
  });
}

absl::StatusOr<double> ExpectedEpisodeLength(const envs::TabularMdp& mdp,
                                             const std::vector<int>& actions) {
  if (static_cast<int>(actions.size()) != mdp.num_states()) {
    return absl::InvalidArgumentError(
        absl::StrCat("the policy has ", actions.size(), " states; the MDP has ", mdp.num_states()));
  }
  for (size_t s = 0; s < actions.size(); ++s) {
    if (actions[s] < 0 || actions[s] >= mdp.num_actions()) {
      return absl::InvalidArgumentError(absl::StrCat("action ", actions[s], " of state ", s,
                                                     " is out of range; the MDP has ",
                                                     mdp.num_actions()));
    }
  }
  // Probability mass of each state before step t, over the states carrying some.
  std::vector<double> mass(static_cast<size_t>(mdp.num_states()), 0.0);
  std::vector<double> next_mass(mass.size(), 0.0);
  std::vector<uint8_t> in_next(mass.size(), 0);  // listed in next_active
  std::vector<int> active;
  std::vector<int> next_active;
  const auto starts = mdp.start_states();
  const auto probabilities = mdp.start_probabilities();
  for (size_t i = 0; i < starts.size(); ++i) {
    if (mass[starts[i]] == 0.0) active.push_back(starts[i]);
    mass[starts[i]] += probabilities[i];
  }
  double length = 0.0;
  for (int t = 1; t <= mdp.max_steps() && !active.empty(); ++t) {
    next_active.clear();
    for (const int s : active) {
      const double m = mass[s];
      mass[s] = 0.0;
      length += m;  // this mass takes step t
      for (const envs::Outcome& o : mdp.outcomes(s, actions[s])) {
        if (o.terminal) continue;
        if (!in_next[o.next_state]) {
          in_next[o.next_state] = 1;
          next_active.push_back(o.next_state);
        }
        next_mass[o.next_state] += m * o.probability;
      }
    }
    for (const int s : next_active) in_next[s] = 0;
    std::swap(mass, next_mass);
    std::swap(active, next_active);
  }
  return length;
}

}  // namespace erpo::baselines
