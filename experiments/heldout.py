#!/usr/bin/env python3
"""Held-out evaluation on random maps (docs/RESULTS.md, "Held-out random maps").

Runs `erpo run` with the given presets on every (shifted, base) pair that `erpo maps` wrote into
a folder, one JSON line per run into a results file (runs already there are not redone), and
prints a markdown table per preset and map size: final exact optimality, how many maps reach
0.95, how many end below the start policy, how many exit 5 (nothing learnt), and the median env
steps to 0.95.

  experiments/heldout.py --erpo BUILD/client/erpo --maps DIR --results FILE
                         [--presets default,mc] [--seed 6] [--max-iterations 3000] [--jobs 2]
"""
import argparse
import concurrent.futures
import glob
import json
import os
import statistics
import subprocess
import sys


def run_one(erpo, shifted, base, preset, seed, max_iterations):
    # Every iteration evaluated: steps_to_95 is read off the curve.
    cmd = [erpo, "run", "--env", shifted, "--base", base, "--preset", preset, "--seed", str(seed), "--eval-every", "1",
           "--set", f"max_iterations={max_iterations}", "--output", "json"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    start = None
    first95 = None
    summary = None
    for line in p.stdout.splitlines():
        try:
            j = json.loads(line)
        except ValueError:
            continue
        if j.get("type") == "iteration":
            if start is None:
                start = j.get("optimality")  # iteration 0 ends on pi_old alone (the guard's reference)
            o = j.get("optimality")
            if o is not None and o >= 0.95 and first95 is None:
                first95 = j["env_steps"]
        elif j.get("type") == "summary":
            summary = j
    key = {"map": os.path.basename(shifted), "preset": preset, "seed": seed, "max_iterations": max_iterations}
    if summary is None or summary.get("optimality") is None:
        return dict(key, error=(p.stderr.strip() or "no summary")[-300:], exit=p.returncode)
    return dict(key, exit=p.returncode, start=start, final=summary["optimality"], steps_to_95=first95,
                env_steps=summary["env_steps"], stop=summary["stop_reason"], result=summary.get("result"))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--erpo", required=True)
    ap.add_argument("--maps", required=True, help="a folder written by erpo maps")
    ap.add_argument("--results", required=True)
    ap.add_argument("--presets", default="default,mc")
    ap.add_argument("--seed", type=int, default=6)
    ap.add_argument("--max-iterations", type=int, default=3000)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()

    pairs = []
    for base in sorted(glob.glob(os.path.join(args.maps, "*-base.env"))):
        shifted = base[: -len("-base.env")] + ".env"
        if os.path.exists(shifted):
            pairs.append((shifted, base))
    if not pairs:
        sys.exit(f"experiments/heldout.py: no map pairs in {args.maps}")
    done = {}
    if os.path.exists(args.results):
        for line in open(args.results):
            r = json.loads(line)
            done[(r["map"], r["preset"], r["seed"], r["max_iterations"])] = r
    todo = [(s, b, p) for p in args.presets.split(",") for s, b in pairs
            if (os.path.basename(s), p, args.seed, args.max_iterations) not in done]
    with open(args.results, "a") as out, concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
        futures = [pool.submit(run_one, args.erpo, s, b, p, args.seed, args.max_iterations) for s, b, p in todo]
        for i, f in enumerate(concurrent.futures.as_completed(futures), 1):
            r = f.result()
            out.write(json.dumps(r) + "\n")
            out.flush()
            done[(r["map"], r["preset"], r["seed"], r["max_iterations"])] = r
            print(f"[{i}/{len(todo)}] {r['map']} {r['preset']}: {r.get('final', r.get('error'))}", file=sys.stderr)

    names = {os.path.basename(s) for s, _ in pairs}
    rows = [r for k, r in done.items() if k[0] in names and k[2] == args.seed and k[3] == args.max_iterations]
    print("| preset | map size | maps | median final optimality | reach 0.95 | end below the start | exit 5 (nothing learnt) | median env steps to 0.95 | errors |")
    print("|---|---|---|---|---|---|---|---|---|")
    sizes = sorted({int(r["map"].split("-")[0].lstrip("abcdefghijklmnopqrstuvwxyz")) for r in rows})
    for preset in args.presets.split(","):
        for size in sizes:
            rs = [r for r in rows if r["preset"] == preset and r["map"].split("-")[0].endswith(str(size))]
            ok = [r for r in rs if "final" in r]
            if not rs:
                continue
            finals = [r["final"] for r in ok]
            below = sum(1 for r in ok if r["start"] is not None and r["final"] < r["start"] - 1e-9)
            steps = [r["steps_to_95"] if r["steps_to_95"] else float("inf") for r in ok]
            med = statistics.median(steps) if steps else float("inf")
            print(f"| {preset} | {size} x {size} | {len(rs)} | {statistics.median(finals):.3f} | "
                  f"{sum(f >= 0.95 for f in finals)} | {below} | {sum(r['exit'] == 5 for r in ok)} | "
                  f"{'not reached' if med == float('inf') else f'{med:.3g}'} | {len(rs) - len(ok)} |")


if __name__ == "__main__":
    main()
