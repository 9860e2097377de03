#!/usr/bin/env python3
"""Articulation variants against today's (issue #19), in one run.

For each scenario named (default: stand, step_floor and the four climbs) and each
articulation (default: multibody, per_leg), runs `trilimb run -q --no-record` on a copy of
the scenario with only `sim.articulation` changed (every other key, dt and solver
iterations included, stays the scenario's own), the variants alternating so that they
share the machine's load. Prints one Markdown row per scenario and articulation: the
verdict with the failed criteria, the base drift and tracking error as the criteria
measured them, the peak cup loads (peel, shear, pull; largest over the cups while held),
and the median real-time factor and CPU seconds (user + system, /usr/bin/time) over the
repeats. Optionally the climb sweep for seeds 0..RUNS-1 per variant.

    cargo build --release
    python3 tools/articulation_table.py [--art multibody,per_leg] [--repeat 5]
        [--scenarios stand,step_floor,...] [--sweep-runs 20] [--jobs 1]
"""

import argparse
import concurrent.futures as cf
import os
import re
import shutil
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from step_table import ROOT, peak_loads, run, set_sim_keys  # noqa: E402

CLIMBS = ["climb_wall", "climb_wall_sudden_obstacle", "climb_wall_two_cups",
          "climb_wall_moving_obstacle"]


def with_art(text, art):
    """The scenario text with [sim] articulation set (and nothing else changed)."""
    return set_sim_keys(text, [f'articulation = "{art}"'])


def measured(out, name):
    """The measured value of criterion `name` in a run's output."""
    m = re.search(rf"^  \[(?:ok|FAIL)\]\s+{name}\s+(\S+ ?\S*)", out, re.M)
    return m.group(1).strip() if m else "-"


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--art", default="multibody,per_leg")
    ap.add_argument("--scenarios", default=",".join(["stand", "step_floor"] + CLIMBS))
    ap.add_argument("--repeat", type=int, default=3, help="runs of each scenario per variant")
    ap.add_argument("--sweep-runs", type=int, default=0)
    ap.add_argument("--sweep", default="worlds/sweeps/climb_wall_sudden_obstacle.toml")
    ap.add_argument("--jobs", type=int, default=1)
    target = os.environ.get("CARGO_TARGET_DIR", str(ROOT / "target"))
    ap.add_argument("--trilimb", default=str(Path(target) / "release/trilimb"))
    args = ap.parse_args()
    arts = args.art.split(",")
    tmp = Path(tempfile.mkdtemp(prefix=".art_table_", dir=ROOT))
    (tmp / "sweeps").mkdir()
    try:
        print("| scenario | articulation | verdict | base drift | tracking | peak peel / shear / pull "
              "| real-time factor (median) | CPU s (median) |")
        print("|---|---|---|---|---|---|---|---|")
        for name in args.scenarios.split(","):
            src = ROOT / "worlds" / f"{name}.toml"
            files = {}
            for a in arts:
                q = tmp / f"{name}__{a}.toml"
                q.write_text(with_art(src.read_text(), a))
                files[a] = q
            results = {a: [] for a in arts}
            for _ in range(args.repeat):
                for a in arts:  # alternating: the variants share the load
                    results[a].append(run(args.trilimb, files[a]))
            for a in arts:
                rs = results[a]
                v, loads, _, out, _ = rs[0]
                failed = re.findall(r"^  \[FAIL\] (\S+)", out, re.M)
                verdict = v + (f" ({', '.join(failed)})" if failed else "")
                if len({r[0] for r in rs}) > 1:
                    verdict += " (verdicts differ between repeats)"
                peak = peak_loads(loads)
                print(f"| {name} | {a} | {verdict} | {measured(out, 'max_body_drift')} | "
                      f"{measured(out, 'max_tracking_error_deg')} | {peak} | "
                      f"{statistics.median(r[4] for r in rs):.1f} | "
                      f"{statistics.median(r[2] for r in rs):.2f} |", flush=True)
        if args.sweep_runs:
            sweep = ROOT / args.sweep
            print()
            print("| sweep | articulation | pass | peak peel / shear / pull | CPU s (sum) |")
            print("|---|---|---|---|---|")
            with cf.ThreadPoolExecutor(args.jobs) as pool:
                for a in arts:
                    q = tmp / "sweeps" / f"{sweep.stem}__{a}.toml"
                    q.write_text(with_art(sweep.read_text(), a))
                    rs = list(pool.map(lambda s, q=q: run(args.trilimb, q, s),
                                       range(args.sweep_runs)))
                    peak = peak_loads([l for r in rs for l in r[1]])
                    fails = [s for s, r in enumerate(rs) if r[0] != "PASS"]
                    print(f"| {sweep.stem}, seeds 0-{args.sweep_runs - 1} | {a} | "
                          f"{args.sweep_runs - len(fails)}/{args.sweep_runs}"
                          f"{' (fail: seeds ' + ', '.join(map(str, fails)) + ')' if fails else ''} | "
                          f"{peak} | {sum(r[2] for r in rs):.0f} |", flush=True)
    finally:
        shutil.rmtree(tmp)


if __name__ == "__main__":
    sys.exit(main())
