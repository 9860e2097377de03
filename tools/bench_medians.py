#!/usr/bin/env python3
"""Medians of the criterion benchmarks (issue #19): for every benchmark under
<target>/criterion and every saved baseline of it (`new` is the last run, others are
named with `--save-baseline`), the median time per iteration and, where the benchmark
declares a throughput in physics steps, the median steps per second.

    cargo bench --bench physics -- --save-baseline before
    python3 tools/bench_medians.py [--target target] [--baselines before,new]
"""

import argparse
import json
import os
from pathlib import Path


def fmt_time(ns):
    for unit, div in (("s", 1e9), ("ms", 1e6), ("µs", 1e3)):
        if ns >= div:
            return f"{ns / div:.3f} {unit}" if unit == "s" else f"{ns / div:.1f} {unit}"
    return f"{ns:.0f} ns"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--target", default=os.environ.get("CARGO_TARGET_DIR", "target"))
    ap.add_argument("--baselines", default="", help="comma-separated, default all")
    args = ap.parse_args()
    root = Path(args.target) / "criterion"
    wanted = [b for b in args.baselines.split(",") if b]
    rows = []
    for bench in sorted(root.glob("*/*/*/benchmark.json")):
        base = bench.parent
        if wanted and base.name not in wanted:
            continue
        meta = json.loads(bench.read_text())
        est = json.loads((base / "estimates.json").read_text())
        median = est["median"]["point_estimate"]
        steps = (meta.get("throughput") or {}).get("Elements")
        rate = f"{steps / (median * 1e-9):,.0f}" if steps else ""
        rows.append((meta["full_id"], base.name, fmt_time(median), rate))
    print("| benchmark | baseline | median time | median steps/s |")
    print("|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")


if __name__ == "__main__":
    main()
