#!/usr/bin/env python3
"""Step size and solver iterations against verdicts and cup loads (issue #19).

For each physics step (sim.dt) and solver iteration count (sim.solver_iterations, the
number of substeps), runs every bundled scenario (worlds/*.toml) once and the climb sweep
(worlds/sweeps/climb_wall_sudden_obstacle.toml) for seeds 0..RUNS-1, with
`trilimb run -q --no-record`, and prints one Markdown table row per setting: the bundled
verdicts that differ from each scenario's verdict at its own setting, the largest peak cup
loads (peel, shear, pull) over the bundled scenarios (but those that judge a cup
loss) and over the sweep, the sweep's pass
count, and the CPU seconds the runs took.

Scenario files are copied, with the two keys set, into a temporary folder beside
worlds/ (so their relative model paths hold) and removed afterwards. A step must divide
the 10 ms control period: 1, 2 and 5 ms (4 ms does not).

    cargo build --release
    python3 tools/step_table.py [--dt 1,2,5] [--iters 1,2,4] [--runs 50] [--jobs 2]
"""

import argparse
import concurrent.futures as cf
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def with_sim(text, dt, iters):
    """The scenario text with [sim] dt and solver_iterations set."""
    lines = text.split("\n")
    out, in_sim, seen_sim = [], False, False
    for line in lines:
        s = line.strip()
        if s.startswith("["):
            if in_sim:
                out += [f"dt = {dt}", f"solver_iterations = {iters}"]
            in_sim = s == "[sim]"
            seen_sim |= in_sim
        if in_sim and re.match(r"(dt|solver_iterations)\s*=", s):
            continue
        out.append(line)
    if in_sim:
        out += [f"dt = {dt}", f"solver_iterations = {iters}"]
    if not seen_sim:
        # Top-level keys come before the first table: put [sim] at the end.
        out += ["", "[sim]", f"dt = {dt}", f"solver_iterations = {iters}"]
    return "\n".join(out)


def run(binary, path, seed=None):
    cmd = [binary, "run", "-q", "--no-record", str(path)]
    if seed is not None:
        cmd += ["--seed", str(seed)]
    t0 = time.process_time()
    r = subprocess.run(cmd, capture_output=True, text=True)
    out = r.stdout + r.stderr
    m = re.search(r"^(PASS|FAIL|TIMEOUT|INTERRUPTED)\b", out, re.M)
    verdict = m.group(1) if m else f"rc{r.returncode}"
    loads = [tuple(map(float, x)) for x in re.findall(
        r"peak load while held: pull ([0-9.]+) N, shear ([0-9.]+) N, peel ([0-9.]+) N", out)]
    wall = re.search(r"simulated ([0-9.]+) s in ([0-9.]+) s wall", out)
    # Scenarios that judge a cup loss (overload, step_floor_unbalanced) load their cups
    # past the limits on purpose: their loads are left out of the peaks.
    if "expect_cup_lost" in out:
        loads = []
    return verdict, loads, float(wall.group(2)) if wall else float("nan"), out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dt", default="1,2,5", help="ms, comma-separated")
    ap.add_argument("--iters", default="1,2,4")
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 2)
    target = os.environ.get("CARGO_TARGET_DIR", str(ROOT / "target"))
    ap.add_argument("--trilimb", default=str(Path(target) / "release/trilimb"))
    ap.add_argument("--sweep", default="worlds/sweeps/climb_wall_sudden_obstacle.toml")
    args = ap.parse_args()
    bundled = sorted((ROOT / "worlds").glob("*.toml"))
    sweep = ROOT / args.sweep
    with cf.ThreadPoolExecutor(args.jobs) as pool:
        # Each scenario's verdict at its own setting.
        own = {p.stem: pool.submit(run, args.trilimb, p) for p in bundled}
        own = {k: f.result()[0] for k, f in own.items()}
        print("own settings: " + ", ".join(f"{k} {v}" for k, v in own.items()), file=sys.stderr)
        print("| dt | iterations | bundled verdicts (changed) | peak peel / shear / pull, bundled | "
              "sweep pass | peak peel / shear / pull, sweep | wall s (bundled + sweep) |")
        print("|---|---|---|---|---|---|---|")
        for dt in [float(x) / 1000 for x in args.dt.split(",")]:
            for it in [int(x) for x in args.iters.split(",")]:
                tmp = Path(tempfile.mkdtemp(prefix=".step_table_", dir=ROOT))
                # Same depth as worlds/sweeps/ for the sweep file's ../../ paths.
                (tmp / "sweeps").mkdir()
                try:
                    files = []
                    for p in bundled:
                        q = tmp / p.name
                        q.write_text(with_sim(p.read_text(), dt, it))
                        files.append(q)
                    sq = tmp / "sweeps" / sweep.name
                    sq.write_text(with_sim(sweep.read_text(), dt, it))
                    fb = {q.stem: pool.submit(run, args.trilimb, q) for q in files}
                    fs = [pool.submit(run, args.trilimb, sq, s) for s in range(args.runs)]
                    rb = {k: f.result() for k, f in fb.items()}
                    rs = [f.result() for f in fs]
                finally:
                    shutil.rmtree(tmp)
                changed = [f"{k} {v[0]}" for k, v in rb.items() if v[0] != own[k]]
                bad = [v for v in rb.values() if v[0].startswith("rc")]
                if bad:
                    print(bad[0][3][:400], file=sys.stderr)

                def peak(results):
                    loads = [l for r in results for l in r[1]]
                    if not loads:
                        return "-"
                    return "%.2f N·m / %.1f N / %.1f N" % (
                        max(l[2] for l in loads), max(l[1] for l in loads), max(l[0] for l in loads))

                passed = sum(r[0] == "PASS" for r in rs)
                wall_b = sum(r[2] for r in rb.values())
                wall_s = sum(r[2] for r in rs)
                print(f"| {dt * 1e3:g} ms | {it} | {', '.join(changed) or 'all as at their own setting'} | "
                      f"{peak(rb.values())} | {passed}/{len(rs)} | {peak(rs)} | {wall_b:.0f} + {wall_s:.0f} |",
                      flush=True)


if __name__ == "__main__":
    sys.exit(main())
