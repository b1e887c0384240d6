"""Tests of experiments/plot_curves.py: its curve arithmetic imported directly, and the script run on
a small results file this test writes."""

import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import unittest
import xml.etree.ElementTree as ET

sys.dont_write_bytecode = True  # importing the script must not leave experiments/__pycache__ behind
SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "experiments",
                      "plot_curves.py")
_spec = importlib.util.spec_from_file_location("plot_curves", SCRIPT)
plot_curves = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(plot_curves)


def run_line(level, method, seed, curve, **fields):
    line = {"level": level, "method": method, "seed": seed, "budget": 10000,
            "optimal_return": 100.0, "curve": curve, "steps_to_95": None, "steps_to_99": None,
            "final_optimality": curve[-1][2] if curve else None,
            "final_greedy_optimality": curve[-1][3] if curve else None,
            "env_steps": curve[-1][0] if curve else 0, "wall_seconds": 0.1, "settings": {}}
    line.update(fields)
    return json.dumps(line)


# Two levels; on frozenlake/level1 erpo's seed 2 stops at its target after 1000 steps while
# seed 1 runs to 10000; ppo has one seed; astar is a planner. One failed run, and one line
# replaced by a later one.
FIXTURE = [
    run_line("frozenlake/level1", "erpo", 1, [[10, 0, 0.1, 0.1], [100, 0, 0.5, 0.6],
                                              [10000, 0, 0.9, 0.9]]),
    run_line("frozenlake/level1", "erpo", 2, [[10, 0, 0.0, 0.0]]),  # replaced below
    run_line("frozenlake/level1", "erpo", 2, [[10, 0, 0.3, 0.3], [1000, 0, 0.99, 1.0]]),
    run_line("frozenlake/level1", "ppo", 1, [[10, 0, -3.0, -3.0], [5000, 0, 0.2, 0.4]]),
    run_line("frozenlake/level1", "astar", 1, [], final_optimality=0.8,
             final_greedy_optimality=0.8, path_length=14),
    run_line("frozenlake/level1", "dqn", 1, [], error="diverged"),
    run_line("cliffwalking/level2", "dqn-b", 3, [[10, 0, 0.2, 0.2], [20, 0, 0.4, 0.4]]),
]


class CurveArithmeticTest(unittest.TestCase):
    def test_step_interpolation_takes_the_last_checkpoint_at_or_before(self):
        points = [(100, 0.2), (1000, 0.9)]
        self.assertEqual(plot_curves.step_values(points, [50, 100, 500, 999, 1000], until=1000),
                         [None, 0.2, 0.2, 0.2, 0.9])

    def test_hold_flat_extends_the_last_value_to_the_longest_run(self):
        points = [(100, 0.2), (1000, 0.9)]
        grid = [100, 1000, 5000, 10000, 20000]
        self.assertEqual(plot_curves.step_values(points, grid, until=1000),
                         [0.2, 0.9, None, None, None])
        self.assertEqual(plot_curves.step_values(points, grid, until=10000),
                         [0.2, 0.9, 0.9, 0.9, None])

    def test_method_curves_hold_the_early_stopper(self):
        runs = plot_curves.read_results(self.fixture)
        erpo = plot_curves.MethodCurves(
            "erpo", [runs[("frozenlake/level1", "erpo", s)] for s in (1, 2)], "optimality")
        self.assertEqual((erpo.seeds, erpo.end, erpo.held), (2, 10000, 1))
        median, low, high = erpo.on_grid([10, 100, 1000, 5000, 10000])
        self.assertEqual(low, [0.1, 0.3, 0.5, 0.5, 0.9])
        self.assertEqual(high, [0.3, 0.5, 0.99, 0.99, 0.99])
        self.assertAlmostEqual(median[3], (0.5 + 0.99) / 2)
        greedy = plot_curves.MethodCurves(
            "erpo", [runs[("frozenlake/level1", "erpo", 2)]], "greedy_optimality")
        self.assertEqual(greedy.on_grid([10, 1000])[0], [0.3, 1.0])

    def test_planner_is_a_flat_value(self):
        runs = plot_curves.read_results(self.fixture)
        astar = plot_curves.MethodCurves("astar", [runs[("frozenlake/level1", "astar", 1)]],
                                         "optimality")
        self.assertEqual(astar.curves, [])
        self.assertEqual(astar.planner_value, 0.8)

    def test_returned_metric_reads_each_runs_own_column(self):
        curve = [[10, 0, 0.3, 0.8], [100, 0, 0.5, 1.0]]
        current = json.loads(run_line("l", "erpo", 1, curve, returned="current"))
        greedy = json.loads(run_line("l", "ppo", 1, curve, returned="greedy"))
        self.assertEqual(plot_curves.MethodCurves("erpo", [current], "returned").curves[0][0],
                         [(10, 0.3), (100, 0.5)])
        self.assertEqual(plot_curves.MethodCurves("ppo", [greedy], "returned").curves[0][0],
                         [(10, 0.8), (100, 1.0)])
        self.assertEqual(plot_curves.MethodCurves("ppo", [greedy], "optimality").curves[0][0],
                         [(10, 0.3), (100, 0.5)])

    def test_log_grid_hits_both_ends(self):
        grid = plot_curves.log_grid(10, 10000, 4)
        self.assertEqual(grid[0], 10)
        self.assertEqual(grid[-1], 10000)
        self.assertAlmostEqual(grid[1], 100)

    def test_y_range_clips_far_negative_values(self):
        self.assertEqual(plot_curves.y_range([0.2, 1.0]), (0.0, 1.05, False))
        self.assertEqual(plot_curves.y_range([-3.0, 1.0]), (-0.5, 1.05, True))

    def test_read_results_replaces_and_skips(self):
        runs = plot_curves.read_results(self.fixture)
        self.assertNotIn(("frozenlake/level1", "dqn", 1), runs)
        self.assertEqual(runs[("frozenlake/level1", "erpo", 2)]["curve"][0][2], 0.3)
        self.assertEqual(len(runs), 5)

    def test_method_colours_are_fixed_by_name(self):
        self.assertEqual(plot_curves.method_color("erpo"), plot_curves.METHOD_COLORS["erpo"])
        self.assertEqual(plot_curves.method_color("sarsa"), plot_curves.method_color("sarsa"))
        self.assertEqual(sorted(["dqn", "zeta", "erpo", "ppo-b"], key=plot_curves.method_sort_key),
                         ["erpo", "ppo-b", "dqn", "zeta"])

    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()  # pylint: disable=consider-using-with
        self.fixture = os.path.join(self.dir.name, "results.jsonl")
        with open(self.fixture, "w", encoding="utf-8") as f:
            f.write("\n".join(FIXTURE) + "\n\n")

    def tearDown(self):
        self.dir.cleanup()


class ScriptTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()  # pylint: disable=consider-using-with
        self.fixture = os.path.join(self.dir.name, "results.jsonl")
        with open(self.fixture, "w", encoding="utf-8") as f:
            f.write("\n".join(FIXTURE) + "\n")
        self.out = os.path.join(self.dir.name, "figures")

    def tearDown(self):
        self.dir.cleanup()

    def run_script(self, *args):
        return subprocess.run([sys.executable, SCRIPT, *args], capture_output=True, text=True,
                              timeout=60, check=False)

    def test_one_valid_svg_per_level_with_the_methods_in_the_legend(self):
        run = self.run_script(self.fixture, "--out", self.out)
        self.assertEqual(run.returncode, 0, run.stderr)
        self.assertEqual(sorted(os.listdir(self.out)),
                         ["cliffwalking-level2.svg", "frozenlake-level1.svg"])
        root = ET.parse(os.path.join(self.out, "frozenlake-level1.svg")).getroot()
        self.assertEqual(root.tag, "{http://www.w3.org/2000/svg}svg")
        texts = root.iter("{http://www.w3.org/2000/svg}text")
        text = " ".join("".join(t.itertext()) for t in texts)
        for label in ("erpo (2 seeds; 1 held flat)", "ppo (1 seed)", "astar (planner) 0.800",
                      "frozenlake/level1", "values below -0.5 drawn at -0.5"):
            self.assertIn(label, text)
        self.assertNotIn("dqn", text)  # its only run failed
        other = ET.parse(os.path.join(self.out, "cliffwalking-level2.svg")).getroot()
        self.assertIn("dqn-b (1 seed)", " ".join(other.itertext()))

    def test_filters_and_png(self):
        run = self.run_script(self.fixture, "--out", self.out, "--levels", "frozenlake/level1",
                              "--methods", "ppo", "--format", "png",
                              "--metric", "greedy_optimality")
        self.assertEqual(run.returncode, 0, run.stderr)
        self.assertEqual(os.listdir(self.out), ["frozenlake-level1.png"])
        with open(os.path.join(self.out, "frozenlake-level1.png"), "rb") as f:
            self.assertEqual(f.read(8), b"\x89PNG\r\n\x1a\n")

    def test_malformed_line_is_exit_2_with_its_number(self):
        with open(self.fixture, "a", encoding="utf-8") as f:
            f.write('{"level": "x", "method": \n')
        run = self.run_script(self.fixture, "--out", self.out)
        self.assertEqual(run.returncode, 2)
        self.assertIn(f"{self.fixture}:{len(FIXTURE) + 1}: not JSON", run.stderr)
        self.assertFalse(os.path.exists(self.out))

    def test_bad_curve_point_names_its_line(self):
        with open(self.fixture, "a", encoding="utf-8") as f:
            f.write(run_line("x", "erpo", 1, [[10, 0, "high", 0]]) + "\n")
        run = self.run_script(self.fixture, "--out", self.out)
        self.assertEqual(run.returncode, 2)
        self.assertIn(f":{len(FIXTURE) + 1}: curve point 0", run.stderr)

    def test_missing_file_and_unknown_level_are_exit_2(self):
        run = self.run_script(os.path.join(self.dir.name, "none.jsonl"), "--out", self.out)
        self.assertEqual(run.returncode, 2)
        self.assertIn("none.jsonl: cannot read", run.stderr)
        run = self.run_script(self.fixture, "--out", self.out, "--levels", "taxi/level9")
        self.assertEqual(run.returncode, 2)
        self.assertIn("no runs of taxi/level9", run.stderr)

    def test_help(self):
        run = self.run_script("--help")
        self.assertEqual(run.returncode, 0)
        for flag in ("--out", "--metric", "--levels", "--methods", "--format"):
            self.assertIn(flag, run.stdout)


if __name__ == "__main__":
    unittest.main()
