#!/usr/bin/python3
# /usr/bin/python3, not `env python3`: deploy/setup.sh installs Debian's python3-matplotlib,
# which only Debian's interpreter sees (a pyenv or venv python3 earlier on PATH does not).
"""Learning curves from an `erpo compare --results` file, one figure per level.

Reads the JSON-lines results file (one run per line: level, method, seed, curve of
[env_steps, wall_seconds, optimality, greedy_optimality] checkpoints, final_optimality, ...) and
writes LEVEL.svg (frozenlake/level1 -> frozenlake-level1.svg) into --out DIR:

  * x: env steps (log scale); y: optimality, the exact expected return over the optimum.
  * one line per learning method: the median over its seeds, shaded from the lowest to the
    highest seed, on a common log-spaced grid of env steps. Between checkpoints a run's value
    is that of its last checkpoint at or before the step (step interpolation). A run that
    stopped before the longest run of its (level, method), having reached its target, keeps
    its last value up to that longest run's end ("held flat"; the legend counts them).
  * planners (no curve, e.g. astar, idastar): a dashed horizontal line at their optimality.
  * thin reference lines at 0.95 and 1.0; values below the readable range (CliffWalking and
    Taxi base policies can be far below 0) are drawn at its bottom edge, and the axis says so.

Lines with "error" are skipped; a later line for the same (level, method, seed) replaces an
earlier one (erpo compare appends). Exit codes as erpo's: 0 done, 1 a figure could not be
written, 2 bad arguments or an unreadable or malformed results file (the message names the line).
"""

import argparse
import importlib.util
import json
import math
import os
import sys
import tempfile
import zlib

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2

# Fixed colours by method name, so a method looks the same in every figure: a learner and its
# "-b" (base-initialised) variant share a hue, the variant lighter.
METHOD_COLORS = {
    "erpo": "#d62728",
    "ppo": "#1f77b4",
    "ppo-b": "#7fb2de",
    "ppo-dr": "#17becf",
    "a2c": "#2ca02c",
    "a2c-b": "#98df8a",
    "dqn": "#9467bd",
    "dqn-b": "#c5b0d5",
    "astar": "#444444",
    "idastar": "#8c564b",
}
# Other methods: a colour picked by a hash of the name (stable across runs and figures).
OTHER_COLORS = ["#ff7f0e", "#e377c2", "#bcbd22", "#7f7f7f", "#8c564b", "#393b79", "#637939"]
METHOD_ORDER = ["erpo", "ppo", "ppo-b", "ppo-dr", "a2c", "a2c-b", "dqn", "dqn-b"]

# Readable y range: optimality is at most 1; far-negative values (a base policy that walks off
# the cliff every episode) would squash every learning curve into a sliver at the top.
Y_TOP = 1.05
Y_FLOOR = -0.5
GRID_POINTS = 200  # per figure: smooth at any budget, small files
# Column of a curve checkpoint; "returned" takes each run's own: the policy its thresholds use
# ("current" -> optimality: ERPO's pi_train, PPO's and A2C's softmax; "greedy" ->
# greedy_optimality: DQN's argmax Q, the planners).
METRICS = {"returned": None, "optimality": 2, "greedy_optimality": 3}
FINAL_FIELDS = {"returned": "final_optimality", "optimality": "final_optimality",
                "greedy_optimality": "final_greedy_optimality"}


def run_column(run, metric):
    """The curve column `metric` reads in `run`."""
    if METRICS[metric] is not None:
        return METRICS[metric]
    return 3 if run.get("returned") == "greedy" else 2


class ResultsError(Exception):
    """A results file that cannot be read or has a malformed line; the message says where."""


def method_color(method):
    if method in METHOD_COLORS:
        return METHOD_COLORS[method]
    return OTHER_COLORS[zlib.crc32(method.encode()) % len(OTHER_COLORS)]


def method_sort_key(method):
    if method in METHOD_ORDER:
        return (0, METHOD_ORDER.index(method), method)
    return (1, 0, method)


def _is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _check_run(run, where):
    for field, kind in (("level", str), ("method", str), ("seed", int)):
        if not isinstance(run.get(field), kind) or isinstance(run.get(field), bool):
            raise ResultsError(f"{where}: '{field}' missing or not a {kind.__name__}")
    curve = run.get("curve", [])
    if not isinstance(curve, list):
        raise ResultsError(f"{where}: 'curve' is not a list")
    previous = -math.inf
    for i, point in enumerate(curve):
        if (not isinstance(point, list) or len(point) < 4
                or not all(_is_number(v) for v in point[:4])):
            raise ResultsError(f"{where}: curve point {i} is not [env_steps, wall_seconds, "
                               "optimality, greedy_optimality]")
        if point[0] < previous:
            raise ResultsError(f"{where}: curve point {i} goes back in env steps")
        previous = point[0]
    for field in ("env_steps", "final_optimality", "final_greedy_optimality"):
        if field in run and run[field] is not None and not _is_number(run[field]):
            raise ResultsError(f"{where}: '{field}' is not a number")


def read_results(path):
    """The runs of a results file: {(level, method, seed): run}, later lines replacing earlier
    ones, failed runs ("error") left out. Raises ResultsError naming the file and line."""
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.readlines()
    except OSError as e:
        raise ResultsError(f"{path}: cannot read: {e.strerror}") from e
    except UnicodeDecodeError as e:
        raise ResultsError(f"{path}: not UTF-8 text ({e.reason})") from e
    runs = {}
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        where = f"{path}:{number}"
        try:
            run = json.loads(line)
        except json.JSONDecodeError as e:
            raise ResultsError(f"{where}: not JSON: {e.msg} (column {e.colno})") from e
        if not isinstance(run, dict):
            raise ResultsError(f"{where}: not a JSON object")
        if run.get("error"):
            continue
        _check_run(run, where)
        runs[(run["level"], run["method"], run["seed"])] = run
    return runs


def run_end(run):
    """The env steps a run covers: its recorded total, or its last checkpoint if later."""
    curve = run.get("curve") or []
    last = curve[-1][0] if curve else 0
    return max(run.get("env_steps") or 0, last)


def step_values(points, grid, until):
    """A curve's value at each grid step: that of the last checkpoint at or before the step;
    None before the first checkpoint and after `until` (where the run has no value).
    `points` are (env_steps, value) in increasing env_steps. Holding a run flat after it stopped
    is calling this with `until` the longest run's end."""
    values = []
    i = -1
    for x in grid:
        while i + 1 < len(points) and points[i + 1][0] <= x:
            i += 1
        values.append(points[i][1] if i >= 0 and x <= until else None)
    return values


def log_grid(start, stop, count=GRID_POINTS):
    """`count` steps from `start` to `stop` (both > 0), evenly spaced on a log scale; the ends
    are exact so the first and last checkpoints fall on the grid."""
    if stop <= start or count < 2:
        return [float(start)]
    ratio = math.log(stop / start) / (count - 1)
    grid = [start * math.exp(ratio * k) for k in range(count)]
    grid[0], grid[-1] = float(start), float(stop)
    return grid


def aggregate(columns):
    """Median, minimum and maximum over the runs at each grid point, of the runs that have a
    value there (None where none has). `columns` is one list of values per run."""
    median, low, high = [], [], []
    for values in zip(*columns):
        present = sorted(v for v in values if v is not None)
        if not present:
            median.append(None)
            low.append(None)
            high.append(None)
            continue
        n = len(present)
        mid = present[n // 2] if n % 2 else 0.5 * (present[n // 2 - 1] + present[n // 2])
        median.append(mid)
        low.append(present[0])
        high.append(present[-1])
    return median, low, high


class MethodCurves:
    """What one method's runs on one level draw: a median line and band, or (planner) a flat
    line. Plain value type."""

    def __init__(self, method, runs, metric):
        self.method = method
        self.seeds = len(runs)
        self.curves = []  # (points, end) of the runs that have a curve
        finals = []
        for run in runs:
            curve = run.get("curve") or []
            column = run_column(run, metric)
            points = [(p[0], p[column]) for p in curve if p[0] > 0]  # log axis: no step 0
            if points:
                self.curves.append((points, run_end(run)))
            else:
                final = run.get(FINAL_FIELDS[metric])
                if final is None:
                    final = run.get("final_optimality")
                if final is not None:
                    finals.append(final)
        # A planner: no run has a curve; its line is the median final value.
        self.planner_value = None
        if not self.curves and finals:
            finals.sort()
            self.planner_value = finals[len(finals) // 2]
        self.end = max((end for _, end in self.curves), default=0)
        self.held = sum(1 for _, end in self.curves if end < self.end)

    def first_step(self):
        return min(points[0][0] for points, _ in self.curves)

    def on_grid(self, grid):
        """(median, low, high) over the runs, each held flat to this method's longest run."""
        return aggregate([step_values(points, grid, self.end) for points, _ in self.curves])


def y_range(values):
    """(bottom, top, clipped) of the y axis for these plotted values."""
    present = [v for v in values if v is not None]
    lowest = min(present, default=0.0)
    bottom = min(0.0, max(Y_FLOOR, lowest - 0.05))
    return bottom, Y_TOP, lowest < Y_FLOOR


def figure_name(level, extension):
    safe = "".join(c if c.isalnum() or c in "._-" else "-" for c in level)
    return f"{safe}.{extension}"


def _clip(values, bottom):
    return [None if v is None else max(v, bottom) for v in values]


def draw_level(level, methods, metric, path, image_format):
    """Writes one level's figure to `path` (whole or not at all)."""
    import matplotlib  # pylint: disable=import-outside-toplevel
    matplotlib.use("Agg")
    matplotlib.rcParams["svg.fonttype"] = "none"  # text stays text: searchable, small
    matplotlib.rcParams["svg.hashsalt"] = "erpo"  # same input, same file
    import matplotlib.pyplot as plt  # pylint: disable=import-outside-toplevel

    learners = [m for m in methods if m.curves]
    planners = [m for m in methods if m.planner_value is not None]
    start = min((m.first_step() for m in learners), default=1)
    stop = max((m.end for m in learners), default=start * 10)
    grid = log_grid(start, max(stop, start))
    drawn = {m.method: m.on_grid(grid) for m in learners}
    everything = [m.planner_value for m in planners]
    for median, low, _ in drawn.values():
        everything += median + low
    bottom, top, clipped = y_range(everything)

    fig, ax = plt.subplots(figsize=(9, 5))
    for m in learners:
        median, low, high = (_clip(v, bottom) for v in drawn[m.method])
        nan = float("nan")
        color = method_color(m.method)
        ax.fill_between(grid, [nan if v is None else v for v in low],
                        [nan if v is None else v for v in high], step="post", color=color,
                        alpha=0.18, linewidth=0)
        label = f"{m.method} ({m.seeds} seed{'s' if m.seeds != 1 else ''}"
        if m.held:
            label += f"; {m.held} held flat"
        label += ")"
        ax.step(grid, [nan if v is None else v for v in median], where="post", color=color,
                linewidth=1.8, label=label)
    for m in planners:
        ax.axhline(max(m.planner_value, bottom), color=method_color(m.method), linestyle="--",
                   linewidth=1.4, label=f"{m.method} (planner) {m.planner_value:.3f}")
    for level_line, style in ((1.0, "-"), (0.95, ":")):
        ax.axhline(level_line, color="#999999", linewidth=0.7, linestyle=style, zorder=0)
    ax.set_xscale("log")
    if learners:
        ax.set_xlim(grid[0], grid[-1])
    ax.set_ylim(bottom, top)
    ax.set_xlabel("env steps")
    metric_name = {"returned": "optimality of the returned policy", "optimality": "optimality",
                   "greedy_optimality": "greedy optimality"}[metric]
    ylabel = f"{metric_name} (return / optimum)"
    if clipped:
        ylabel += f"\nvalues below {bottom:g} drawn at {bottom:g}"
    ax.set_ylabel(ylabel)
    seeds = sorted({m.seeds for m in learners})
    seed_text = (f"{seeds[0]} seed{'s' if seeds[0] != 1 else ''}" if len(seeds) == 1
                 else f"{seeds[0]}-{seeds[-1]} seeds" if seeds else "planners only")
    ax.set_title(f"{level}: {metric_name} over env steps ({seed_text})")
    ax.grid(True, which="major", color="#e5e5e5", linewidth=0.6)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    caption = ("Lines: median over seeds, shaded min to max; value at a step = last checkpoint "
               "at or before it.")
    if any(m.held for m in learners):
        caption += ("\nHeld flat: a run that stopped early at its target keeps its last value "
                    "up to the longest run of its method. Thin lines: 0.95 and 1.0.")
    else:
        caption += " Thin lines: 0.95 and 1.0."
    fig.text(0.01, 0.005, caption, fontsize=7, color="#555555", va="bottom")
    fig.subplots_adjust(bottom=0.17 if "\n" in caption else 0.15, right=0.74)

    directory = os.path.dirname(path) or "."
    fd, temp = tempfile.mkstemp(prefix=".plot-", suffix="." + image_format, dir=directory)
    try:
        with os.fdopen(fd, "wb") as f:
            fig.savefig(f, format=image_format, metadata={"Date": None} if image_format == "svg"
                        else None, dpi=120)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temp, 0o666 & ~umask)  # mkstemp makes it private; a figure is for sharing
        os.replace(temp, path)
    except BaseException:
        if os.path.exists(temp):
            os.remove(temp)
        raise
    finally:
        plt.close(fig)


def _names(values):
    """--levels a,b --levels c -> [a, b, c]."""
    names = []
    for value in values or []:
        names += [v.strip() for v in value.split(",") if v.strip()]
    return names


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog="plot_curves.py",
        description="Draws learning curves (optimality over env steps, one line per method: "
        "median over seeds, band min..max) from an `erpo compare --results` file, one figure "
        "per level named after it (frozenlake/level1 -> frozenlake-level1.svg).",
        epilog="Exit codes: 0 done, 1 a figure could not be written, 2 bad arguments or a "
        "malformed results file.")
    parser.add_argument("results", help="JSON-lines results file written by erpo compare")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="directory for the figures (created if missing)")
    parser.add_argument("--metric", choices=sorted(METRICS), default="returned",
                        help="curve column to plot: 'returned' (default) the policy each run's "
                        "thresholds use (ERPO's pi_train, PPO/A2C softmax, DQN greedy), "
                        "'optimality' the policy it acts with, 'greedy_optimality' its greedy policy")
    parser.add_argument("--levels", action="append", metavar="LEVEL[,LEVEL...]",
                        help="only these levels (default: every level in the file)")
    parser.add_argument("--methods", action="append", metavar="METHOD[,METHOD...]",
                        help="only these methods, in this order in the legend (default: all; "
                        "erpo, ppo, ppo-b, ppo-dr, a2c, a2c-b, dqn, dqn-b, then others)")
    parser.add_argument("--format", choices=["svg", "png"], default="svg", dest="image_format",
                        help="image format (default svg)")
    return parser.parse_args(argv)


def plot(runs, out_dir, metric="returned", levels=None, methods=None, image_format="svg"):
    """Writes one figure per level of `runs` (as read_results returns) into out_dir; returns
    the paths written, in level order."""
    by_level = {}
    for (level, method, _), run in sorted(runs.items(), key=lambda kv: kv[0]):
        by_level.setdefault(level, {}).setdefault(method, []).append(run)
    written = []
    for level in (levels if levels else sorted(by_level)):
        present = by_level.get(level, {})
        order = methods if methods else sorted(present, key=method_sort_key)
        curves = [MethodCurves(m, present[m], metric) for m in order if m in present]
        curves = [c for c in curves if c.curves or c.planner_value is not None]
        if not curves:
            continue
        path = os.path.join(out_dir, figure_name(level, image_format))
        draw_level(level, curves, metric, path, image_format)
        written.append(path)
    return written


SYSTEM_PYTHON = "/usr/bin/python3"


def _reexec_with_system_python():
    """Run under Debian's python3 when this interpreter has no matplotlib (`python3 plot_curves.py`
    with a pyenv python3 first on PATH, as experiments/results calls it). Returns only when that is
    not possible or already tried."""
    if importlib.util.find_spec("matplotlib") is not None:  # found, not imported: cheap
        return
    if os.environ.get("ERPO_PLOT_REEXEC") or not os.path.exists(SYSTEM_PYTHON):
        return
    if os.path.realpath(sys.executable) == os.path.realpath(SYSTEM_PYTHON):
        return
    os.environ["ERPO_PLOT_REEXEC"] = "1"
    os.execv(SYSTEM_PYTHON, [SYSTEM_PYTHON, os.path.abspath(__file__)] + sys.argv[1:])


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    if argv is None:
        _reexec_with_system_python()
    try:
        runs = read_results(args.results)
    except ResultsError as e:
        print(f"plot_curves: {e}", file=sys.stderr)
        return EXIT_USAGE
    levels = _names(args.levels)
    methods = _names(args.methods)
    known_levels = {level for level, _, _ in runs}
    missing = [level for level in levels if level not in known_levels]
    if missing:
        print(f"plot_curves: {args.results} has no runs of {', '.join(missing)}; levels: "
              f"{', '.join(sorted(known_levels)) or 'none'}", file=sys.stderr)
        return EXIT_USAGE
    try:
        os.makedirs(args.out, exist_ok=True)
        written = plot(runs, args.out, args.metric, levels, methods, args.image_format)
    except ImportError as e:
        print(f"plot_curves: {e}; install Debian's python3-matplotlib (deploy/setup.sh) and run "
              "with /usr/bin/python3", file=sys.stderr)
        return EXIT_FAILURE
    except OSError as e:
        print(f"plot_curves: cannot write into {args.out}: {e.strerror}", file=sys.stderr)
        return EXIT_FAILURE
    if not written:
        print(f"plot_curves: nothing to plot in {args.results} (no successful runs of the "
              "chosen levels and methods)", file=sys.stderr)
        return EXIT_USAGE
    for path in written:
        print(path)
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
