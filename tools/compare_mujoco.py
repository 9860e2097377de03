#!/usr/bin/env python3
"""MuJoCo and trilimb side by side on the same robot standing still (issue #19).

Loads models/three_limb.urdf in MuJoCo with a free base, the three cups welded to the
floor where they stand, the nine worm joints as position servos holding the start stance
(the sidecar's stiffness, damping, armature and hold torque), the nine ankle axes passive
on the sidecar's springs, 1 ms steps, implicitfast, one thread. It steps 10.5 simulated
seconds (as trilimb's worlds/stand.toml) in MuJoCo's own C loop (mujoco.rollout, one
thread), then runs `trilimb run worlds/stand.toml --no-record` as a whole process, each
`--repeat` times, alternating, and prints steps per second, the real-time factor and the
base drift of both, and their ratio.

    pip install mujoco            # optional, not needed by trilimb or its CI
    cargo build --release
    python3 tools/compare_mujoco.py [--repeat 3] [--trilimb target/release/trilimb ...]
        [--articulation cup_rooted ...]

Each run alternates MuJoCo and every given trilimb binary (under each `--articulation`,
written into a temporary copy of worlds/stand.toml; default the scenario's own); the
table shows medians.
"""

import argparse
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout

ROOT = Path(__file__).resolve().parent.parent
DURATION = 10.5  # s, as worlds/stand.toml
DT = 0.001


def stance(sidecar, scenario):
    """Joint angles (rad) of the start stance: hip pitch and knee from the scenario (or
    trilimb's defaults), hip yaw 0, each ankle pitch turning its cup straight down."""
    robot = scenario.get("robot", {})
    pitch = math.radians(robot.get("stance_hip_pitch_deg", 20.0))
    knee = math.radians(robot.get("stance_knee_deg", -120.0))
    q = {}
    for limb in sidecar["limb"]:
        yaw_j, pitch_j, knee_j = limb["worm"]
        q[yaw_j], q[pitch_j], q[knee_j] = 0.0, pitch, knee
        for a in limb["ankle"]:
            q[a] = 0.0
    return q


def build(sidecar, q0):
    spec = mujoco.MjSpec.from_file(str(ROOT / "models/three_limb.urdf"))
    spec.option.timestep = DT
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.body("base_link").add_freejoint()
    # The robot meets the floor, never itself (as in trilimb).
    for g in spec.geoms:
        g.contype, g.conaffinity = 1, 0
    floor = spec.worldbody.add_geom()
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [2.0, 2.0, 0.1]
    floor.contype, floor.conaffinity = 0, 1
    floor.friction = [0.8, 0.005, 0.0001]
    worm, ankle = sidecar["worm"], sidecar["ankle"]
    for limb in sidecar["limb"]:
        for name in limb["worm"]:
            j = spec.joint(name)
            j.armature = worm["armature"]
            act = spec.add_actuator()
            act.name = name
            act.target = name
            act.trntype = mujoco.mjtTrn.mjTRN_JOINT
            act.set_to_position(kp=worm["stiffness"], kv=worm["damping"])
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-worm["hold_torque"], worm["hold_torque"]]
        for name in limb["ankle"]:
            j = spec.joint(name)
            j.stiffness = [ankle["stiffness"], 0.0, 0.0] if hasattr(j.stiffness, "__len__") else ankle["stiffness"]
            j.damping = [ankle["damping"], 0.0, 0.0] if hasattr(j.damping, "__len__") else ankle["damping"]
            j.springref = 0.0
        eq = spec.add_equality()
        eq.type = mujoco.mjtEq.mjEQ_WELD
        eq.objtype = mujoco.mjtObj.mjOBJ_BODY
        eq.name1 = "world"
        eq.name2 = limb["cup"]
        # A held cup has no contact with its plate (as in trilimb): the weld carries it.
        ex = spec.add_exclude()
        ex.bodyname1, ex.bodyname2 = "world", limb["cup"]
    m = spec.compile()
    d = mujoco.MjData(m)
    for name, v in q0.items():
        d.qpos[m.jnt_qposadr[m.joint(name).id]] = v
    # Base height: the lowest cup face on the floor (z = 0).
    base_q = m.jnt_qposadr[m.joint(0).id]
    d.qpos[base_q : base_q + 7] = [0, 0, 0, 1, 0, 0, 0]
    mujoco.mj_kinematics(m, d)
    # The ankle pitch that turns each cup axis (its x) straight down.
    for limb in sidecar["limb"]:
        jid = m.joint(limb["ankle"][1]).id
        adr = m.jnt_qposadr[jid]
        cup = m.body(limb["cup"]).id

        def misalign(a):
            d.qpos[adr] = a
            mujoco.mj_kinematics(m, d)
            return 1.0 + d.xmat[cup].reshape(3, 3)[:, 0] @ np.array([0.0, 0.0, 1.0])

        lo, hi = m.jnt_range[jid]
        g = 0.618033988749895
        for _ in range(80):
            a, b = hi - g * (hi - lo), lo + g * (hi - lo)
            if misalign(a) < misalign(b):
                hi = b
            else:
                lo = a
        d.qpos[adr] = 0.5 * (lo + hi)
    mujoco.mj_kinematics(m, d)
    lowest = min(
        min(d.geom_xpos[gi][2] - geom_half_height(m, gi) for gi in range(m.ngeom) if m.geom_bodyid[gi] == m.body(l["cup"]).id)
        for l in sidecar["limb"]
    )
    d.qpos[base_q + 2] = -lowest
    mujoco.mj_forward(m, d)
    # Weld each cup where it stands: the weld point (anchor, in body 2's frame) is the cup's
    # origin, relpose the cup's pose seen from body 1, the world.
    for i, limb in enumerate(sidecar["limb"]):
        cup = m.body(limb["cup"]).id
        m.eq_data[i, 0:3] = 0.0
        m.eq_data[i, 3:6] = d.xpos[cup]
        m.eq_data[i, 6:10] = d.xquat[cup]
        m.eq_data[i, 10] = 1.0
    mujoco.mj_forward(m, d)
    eq_err = np.abs(d.efc_pos[d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY]).max()
    ctrl = np.array([d.qpos[m.jnt_qposadr[m.actuator_trnid[a, 0]]] for a in range(m.nu)])
    return m, d, ctrl, eq_err


def geom_half_height(m, gi):
    """Half extent of a cup geom along world z when the cup axis points down."""
    if m.geom_type[gi] == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return m.geom_size[gi][1]
    return m.geom_rbound[gi]


def mujoco_stand(m, d, ctrl):
    """Steps/s and base drift (mm) of 10.5 s in MuJoCo's C loop, one thread."""
    nstep = int(round(DURATION / DT))
    state0 = np.zeros(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(m, d, state0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    control = np.tile(ctrl, (1, nstep, 1))
    data = mujoco.MjData(m)
    t0 = time.perf_counter()
    state, _ = rollout.rollout(m, data, state0[None, :], control, nstep=nstep)
    wall = time.perf_counter() - t0
    # FULLPHYSICS: time, qpos, qvel, act, ...: the free joint's position is qpos[0:3].
    base0 = d.qpos[0:3]
    drift = np.linalg.norm(state[0, :, 1:4] - base0, axis=1).max()
    return nstep / wall, DURATION / wall, drift * 1e3


def stand_scenario(articulation, tmp):
    """worlds/stand.toml, or a copy of it in `tmp` run under `articulation`."""
    path = ROOT / "worlds/stand.toml"
    if articulation is None:
        return path
    text = path.read_text()
    text = text.replace('model = "../models/', f'model = "{ROOT}/models/')
    text = re.sub(r'(?m)^articulation = .*$', "", text)
    text = text.replace("[sim]", f'[sim]\narticulation = "{articulation}"', 1)
    if "[sim]" not in text:
        text += f'\n[sim]\narticulation = "{articulation}"\n'
    out = Path(tmp) / f"stand-{articulation}.toml"
    out.write_text(text)
    return out


def trilimb_stand(binary, scenario):
    t0 = time.perf_counter()
    out = subprocess.run(
        [binary, "run", str(scenario), "--no-record", "--quiet"],
        capture_output=True, text=True, check=False,
    )
    wall = time.perf_counter() - t0
    text = out.stdout + out.stderr
    drift = float(re.search(r"max_body_drift\s+([0-9.]+) mm", text).group(1))
    track = float(re.search(r"max_tracking_error_deg\s+([0-9.]+) deg", text).group(1))
    verdict = text.split()[0]
    return DURATION / DT / wall, DURATION / wall, drift, track, verdict


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    target = os.environ.get("CARGO_TARGET_DIR", str(ROOT / "target"))
    ap.add_argument("--trilimb", action="append", metavar="BINARY",
                    help="a trilimb binary (repeat to compare builds in one run; "
                    "default <target>/release/trilimb)")
    ap.add_argument("--articulation", action="append", metavar="NAME",
                    help="run trilimb under this [sim] articulation too (repeat; "
                    "default: the scenario's own)")
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="compare_mujoco-")
    binaries = [(b, a, stand_scenario(a, tmp))
                for b in (args.trilimb or [str(Path(target) / "release/trilimb")])
                for a in (args.articulation or [None])]
    sidecar = tomllib.loads((ROOT / "models/three_limb.toml").read_text())
    scenario = tomllib.loads((ROOT / "worlds/stand.toml").read_text())
    m, d, ctrl, eq_err = build(sidecar, stance(sidecar, scenario))
    print(f"MuJoCo {mujoco.__version__}: nq {m.nq}, nv {m.nv} DoF, {m.neq} welds "
          f"(error at start {eq_err:.1e}), {m.nu} position servos, dt {DT * 1e3:.0f} ms, "
          f"implicitfast, one thread")
    mj, tl = [], [[] for _ in binaries]
    for _ in range(args.repeat):
        mj.append(mujoco_stand(m, d, ctrl))
        for rows, (binary, _, scenario) in zip(tl, binaries):
            rows.append(trilimb_stand(binary, scenario))
    med = lambda rows, k: statistics.median(r[k] for r in rows)
    print()
    print("| engine | steps/s (median of %d) | real-time factor | base drift | runs |" % args.repeat)
    print("|---|---|---|---|---|")
    print(f"| MuJoCo {mujoco.__version__}, 10.5 s in its C loop | {med(mj, 0):,.0f} | "
          f"{med(mj, 1):.1f} | {med(mj, 2):.3f} mm | "
          + ", ".join(f"{r[0]:,.0f}" for r in mj) + " |")
    for rows, (binary, art, _) in zip(tl, binaries):
        print(f"| trilimb `{binary} run worlds/stand.toml --no-record`"
              f"{', articulation ' + art if art else ''}, whole process | "
              f"{med(rows, 0):,.0f} | {med(rows, 1):.1f} | {med(rows, 2):.3f} mm (tracking "
              f"{med(rows, 3):.3f} deg, {rows[0][4]}) | "
              + ", ".join(f"{r[0]:,.0f}" for r in rows) + " |")
    print()
    for rows, (binary, art, _) in zip(tl, binaries):
        print(f"trilimb ({binary}{', ' + art if art else ''}) / MuJoCo real-time factor: "
              f"{med(rows, 1) / med(mj, 1):.2f}")


if __name__ == "__main__":
    sys.exit(main())
