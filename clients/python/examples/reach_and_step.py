#!/usr/bin/env python3
"""An external planner in Python for trilimb (standard library only).

Reach tasks ([task.reach], e.g. worlds/reach_static.toml): shift the body over the other
two cups, let the cup go, then carry the cup face along a straight line to the target,
each waypoint solved by this file's own IK on the kinematics the bench sent in its hello;
correct from the measured cup until it is within half the tolerance.

Scripted tasks ([[task.step]], e.g. worlds/step_floor.toml): carry the steps out as the
scenario states them.

    trilimb run worlds/reach_static.toml --external "python3 clients/python/examples/reach_and_step.py"
"""

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import trilimb_planner as tp  # noqa: E402

#: Waypoints of the straight line, the joints' mean speed (rad/s), the most correction
#: moves, the wait for the ankle brakes after a release (s), the balance shift's time (s).
WAYPOINTS = 12
SPEED = 0.15
MAX_MOVES = 4
BRAKE_WAIT = 0.3
SHIFT_TIME = 3.0
#: The modelled planning time of a move (s): reported as the planner's work, so that the
#: log stays the same bit for bit (a measured time would differ from run to run).
MODELLED_WORK = 0.001


class ReachAndStep(tp.Planner):
    name = "python reach_and_step"

    def start(self, hello):
        self.moves = 0

    def solve(self, obs):
        if self.task["reach"] or self.task["steps"]:
            return "exact", "a straight line to the target, or the scenario's steps"
        return "infeasible", "this example takes a reach or a scripted task, not a climb"

    def next(self, obs):
        self.moves += 1
        if self.task["steps"]:
            return self.script() if self.moves == 1 else tp.DONE
        return self.reach(obs)

    def script(self):
        out = []
        for s in self.task["steps"]:
            k = s["kind"]
            if k == "hold":
                out.append(tp.wait(s["duration"]))
            elif k == "shift_body":
                if s["by"] is not None:
                    out.append(tp.shift(s["duration"], by=s["by"]))
                elif s["unload"] is not None:
                    out.append(tp.shift(s["duration"], unload=s["unload"], margin=s["margin"]))
                else:
                    out.append(tp.shift(s["duration"], centroid=True))
            elif k == "release":
                out.append(tp.release(s["limb"]))
            elif k == "swing":
                out.append(tp.swing_ankle(s["limb"], s["by"], s["lift"], s["duration"]))
            elif k == "attach":
                out.append(tp.attach(s["limb"], s["timeout"]))
        return out

    def reach(self, obs):
        r = self.task["reach"]
        limb = r["limb"]
        if self.moves == 1:
            return [
                tp.shift(SHIFT_TIME, unload=limb, margin=r["balance_margin"]),
                tp.release(limb),
                tp.wait(BRAKE_WAIT),
            ]
        cup = next(c for c in obs["cups"] if c["limb"] == limb)
        error = tp.sub(r["target"], cup["face"])
        if tp.norm(error) <= r["tolerance"] / 2.0:
            return tp.DONE
        if self.moves > MAX_MOVES + 1:
            return tp.failed("%.1f mm off after %d moves" % (tp.norm(error) * 1e3, MAX_MOVES))
        # Plan from the commanded joints (the measured ankle angles: braked); the goal in
        # those terms corrects the servos' sag under load.
        m = self.model
        q = list(obs["targets"])
        for j in m.limbs[limb]["ankle"]:
            q[j] = obs["q"][j]
        base = obs["plan_base"]
        start = m.cup_face(base, q, limb)
        goal = tp.add(r["target"], tp.sub(start, cup["face"]))
        worm = m.limbs[limb]["worm"]
        path = []
        for i in range(1, WAYPOINTS + 1):
            point = tp.add(start, tp.scale(tp.sub(goal, start), i / WAYPOINTS))
            angles, miss = m.face_ik(base, q, limb, point)
            if miss > r["tolerance"] / 4.0:
                return tp.failed("waypoint %d is out of reach (%.1f mm short)" % (i, miss * 1e3))
            for j, a in zip(worm, angles):
                q[j] = a
            path.append(angles)
        first = [obs["targets"][j] for j in worm]
        travel = sum(max(abs(b - a) for a, b in zip(p, n)) for p, n in zip([first] + path, path))
        self.work_seconds = MODELLED_WORK
        return [tp.swing_joints(limb, path, max(travel / SPEED, 0.5), settle_tolerance=0.002, settle_timeout=1.0)]


if __name__ == "__main__":
    tp.run(ReachAndStep())
