#!/usr/bin/env python3
"""Step size and solver iterations against verdicts and cup loads (issue #19).

For each physics step (sim.dt) and solver iteration count (sim.solver_iterations, the
number of substeps), runs every bundled scenario (worlds/*.toml) once and the climb sweep
(worlds/sweeps/climb_wall_sudden_obstacle.toml) for seeds 0..RUNS-1, with
`trilimb run -q --no-record`, and prints one Markdown table row per setting: the bundled
verdicts that differ from each scenario's verdict at its own setting, the largest peak cup
loads (peel, shear, pull) over the bundled scenarios (but those that judge a cup
loss) and over the sweep, the sweep's pass count, the wall-clock seconds the setting took
(JOBS runs at a time), the CPU seconds its runs took (user + system, from /usr/bin/time:
less sensitive to a shared machine's load) and the median real-time factor of a sweep run.

Scenario files are copied, with the keys set, into a temporary folder beside worlds/ (so
their relative model paths hold) and removed afterwards. The control period must be a
whole number of physics steps: where the step does not divide the scenario's 10 ms
period (4 ms), the control period becomes the nearest whole number of steps, shorter on a
tie (4 ms: 8 ms, 125 Hz), and the table says so.

    cargo build --release
    python3 tools/step_table.py [--dt 1,2,4] [--iters 1,2,4] [--runs 50] [--jobs 2]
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


CONTROL_PERIOD = 0.01  # s, every bundled scenario's (100 Hz)


def control_rate(dt):
    """Hz: 100, or where dt does not divide 10 ms the nearest whole number of steps."""
    steps = CONTROL_PERIOD / dt
    if abs(steps - round(steps)) < 1e-9:
        return None
    n = max(1, int(steps))  # the shorter period on a tie (2.5 steps: 2)
    if abs((n + 1) - steps) < abs(steps - n):
        n += 1
    return 1.0 / (n * dt)


def with_sim(text, dt, iters, art=None):
    """The scenario text with [sim] dt and solver_iterations (and control_rate where
    needed, articulation when given) set."""
    keys = [f"dt = {dt}", f"solver_iterations = {iters}"]
    rate = control_rate(dt)
    if rate is not None:
        keys.append(f"control_rate = {rate:g}")
    if art is not None:
        keys.append(f'articulation = "{art}"')
    return set_sim_keys(text, keys)


def set_sim_keys(text, keys):
    """The scenario text with the [sim] lines `keys` ("name = value") in place of any
    it had for those names."""
    names = "|".join(k.split(" ")[0] for k in keys)
    lines = text.split("\n")
    out, in_sim, seen_sim = [], False, False
    for line in lines:
        s = line.strip()
        if s.startswith("["):
            if in_sim:
                out += keys
            in_sim = s == "[sim]"
            seen_sim |= in_sim
        if in_sim and re.match(rf"({names})\s*=", s):
            continue
        out.append(line)
    if in_sim:
        out += keys
    if not seen_sim:
        # Top-level keys come before the first table: put [sim] at the end.
        out += ["", "[sim]"] + keys
    return "\n".join(out)


def run(binary, path, seed=None):
    cmd = ["/usr/bin/time", "-f", "CPU %U %S", binary, "run", "-q", "--no-record", str(path)]
    if seed is not None:
        cmd += ["--seed", str(seed)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    out = r.stdout + r.stderr
    cpu = re.findall(r"^CPU ([0-9.]+) ([0-9.]+)$", out, re.M)
    cpu = float(cpu[-1][0]) + float(cpu[-1][1]) if cpu else float("nan")
    m = re.search(r"^(PASS|FAIL|TIMEOUT|INTERRUPTED)\b", out, re.M)
    verdict = m.group(1) if m else f"rc{r.returncode}"
    loads = [tuple(map(float, x)) for x in re.findall(
        r"peak load while held: pull ([0-9.]+) N, shear ([0-9.]+) N, peel ([0-9.]+) N", out)]
    wall = re.search(r"simulated ([0-9.]+) s in ([0-9.]+) s wall", out)
    # Scenarios that judge a cup loss (overload, step_floor_unbalanced) load their cups
    # past the limits on purpose: their loads are left out of the peaks.
    if "expect_cup_lost" in out:
        loads = []
    rtf = float(wall.group(1)) / max(float(wall.group(2)), 1e-9) if wall else float("nan")
    return verdict, loads, cpu, out, rtf


def peak_loads(loads):
    """The largest peel, shear and pull over (pull, shear, peel) cup loads, as text."""
    if not loads:
        return "-"
    return "%.2f N·m / %.1f N / %.1f N" % (
        max(l[2] for l in loads), max(l[1] for l in loads), max(l[0] for l in loads))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dt", default="1,2,4", help="ms, comma-separated")
    ap.add_argument("--iters", default="1,2,4")
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 2)
    target = os.environ.get("CARGO_TARGET_DIR", str(ROOT / "target"))
    ap.add_argument("--trilimb", default=str(Path(target) / "release/trilimb"))
    ap.add_argument("--sweep", default="worlds/sweeps/climb_wall_sudden_obstacle.toml")
    ap.add_argument("--articulation", default=None,
                    help="also set sim.articulation (multibody, hybrid, impulse, per_leg, cup_rooted)")
    ap.add_argument("--skip", default="",
                    help="comma-separated DT:ITERS settings already measured, e.g. 1:1")
    ap.add_argument("--only", default=None,
                    help="comma-separated scenario stems: run only these bundled scenarios")
    args = ap.parse_args()
    bundled = sorted((ROOT / "worlds").glob("*.toml"))
    if args.only:
        bundled = [p for p in bundled if p.stem in args.only.split(",")]
    sweep = ROOT / args.sweep
    with cf.ThreadPoolExecutor(args.jobs) as pool:
        # Each scenario's verdict at its own setting.
        own = {p.stem: pool.submit(run, args.trilimb, p) for p in bundled}
        own = {k: f.result()[0] for k, f in own.items()}
        print("own settings: " + ", ".join(f"{k} {v}" for k, v in own.items()), file=sys.stderr)
        print("| dt | iterations | bundled verdicts (changed) | peak peel / shear / pull, bundled | "
              "sweep pass | peak peel / shear / pull, sweep | wall s | CPU s (bundled + sweep) | "
              "sweep run, median real-time factor |")
        print("|---|---|---|---|---|---|---|---|---|")
        for dt in [float(x) / 1000 for x in args.dt.split(",")]:
            for it in [int(x) for x in args.iters.split(",")]:
                if f"{dt * 1e3:g}:{it}" in args.skip.split(","):
                    continue
                started = time.monotonic()
                tmp = Path(tempfile.mkdtemp(prefix=".step_table_", dir=ROOT))
                # Same depth as worlds/sweeps/ for the sweep file's ../../ paths.
                (tmp / "sweeps").mkdir()
                try:
                    files = []
                    for p in bundled:
                        q = tmp / p.name
                        q.write_text(with_sim(p.read_text(), dt, it, args.articulation))
                        files.append(q)
                    sq = tmp / "sweeps" / sweep.name
                    sq.write_text(with_sim(sweep.read_text(), dt, it, args.articulation))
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
                    return peak_loads([l for r in results for l in r[1]])

                passed = sum(r[0] == "PASS" for r in rs)
                cpu_b = sum(r[2] for r in rb.values())
                cpu_s = sum(r[2] for r in rs)
                wall = time.monotonic() - started
                rtf = sorted(r[4] for r in rs)
                rtf = rtf[len(rtf) // 2] if rtf else float("nan")
                rate = control_rate(dt)
                dts = f"{dt * 1e3:g} ms" + (f" ({rate:g} Hz control)" if rate else "")
                fails = sorted(set(k for r in rs if r[0] != "PASS"
                                   for k in re.findall(r"^  \[FAIL\] (\S+)", r[3], re.M)))
                if fails:
                    print(f"sweep failures at {dts}, {it}: criteria {', '.join(fails)}", file=sys.stderr)
                print(f"| {dts} | {it} | {', '.join(changed) or 'all as at their own setting'} | "
                      f"{peak(rb.values())} | {passed}/{len(rs)} | {peak(rs)} | {wall:.0f} | "
                      f"{cpu_b:.0f} + {cpu_s:.0f} | {rtf:.1f} |",
                      flush=True)


if __name__ == "__main__":
    sys.exit(main())
