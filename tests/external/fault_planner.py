#!/usr/bin/env python3
"""A planner that breaks on purpose, for tests/external.rs: it answers the bench's hello
and first `next` like a good planner (the balance shift and release of a reach), then, at
the second `next`, does what its argument names:

crash         writes a line to stderr and exits with status 3
hang          sleeps past any budget
exit_early    exits with status 0 without answering
malformed     answers with a line that is not JSON
nan           answers a step whose duration is NaN
joint_count   answers a joint waypoint with 2 angles for the 3 driven joints
unknown_limb  answers a swing of limb 'd'
out_of_range  answers a joint waypoint past the knee's limit
wrong_id      answers with the id of an earlier message
half_speed    breaks nothing: asks for swing ticks, swings the yaw 0.1 rad in a 1 s path
              followed at half speed, then says done
record        breaks nothing: writes every message it gets to stderr (one JSON object a
              line), asks for swing ticks, swings in place, then says done
"""

import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "clients", "python"))

import trilimb_planner as tp  # noqa: E402

MODE = sys.argv[1]


def send(line):
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


class Faulty(tp.Planner):
    name = "fault " + MODE
    swing_ticks = MODE in ("record", "half_speed")

    def swing(self, obs, swing):
        return {"rate": 0.5 if MODE == "half_speed" else 1.0}

    def start(self, hello):
        self.nexts = 0

    def next(self, obs):
        self.nexts += 1
        limb = self.task["reach"]["limb"]
        if self.nexts == 1:
            return [tp.shift(1.0, unload=limb, margin=0.06), tp.release(limb), tp.wait(0.3)]
        worm = self.model.limbs[limb]["worm"]
        here = [obs["targets"][j] for j in worm]
        if MODE == "record":
            return [tp.swing_joints(limb, [here], 0.5)] if self.nexts == 2 else tp.DONE
        if MODE == "half_speed":
            return [tp.swing_joints(limb, [[here[0] + 0.1] + here[1:]], 1.0)] if self.nexts == 2 else tp.DONE
        tp.log("fault_planner: %s at t = %.3f s" % (MODE, obs["time"]))
        if MODE == "crash":
            sys.exit(3)
        if MODE == "hang":
            time.sleep(3600)
        if MODE == "exit_early":
            sys.exit(0)
        if MODE == "joint_count":
            return [tp.swing_joints(limb, [here[:2]], 1.0)]
        if MODE == "unknown_limb":
            return [tp.swing_joints("d", [here], 1.0)]
        if MODE == "out_of_range":
            knee = self.model.joints[worm[2]]
            return [tp.swing_joints(limb, [here[:2] + [knee["upper"] + 0.5]], 1.0)]
        raise SystemExit("unknown mode " + MODE)


def main():
    planner = Faulty()
    for line in sys.stdin:
        msg = json.loads(line)
        if MODE == "record":
            sys.stderr.write(line)
        if msg["type"] == "end":
            return
        if msg["type"] == "next" and getattr(planner, "nexts", 0) == 1:
            if MODE == "malformed":
                tp.log("fault_planner: malformed")
                send("steps: [wait 1 s]")
                continue
            if MODE == "nan":
                tp.log("fault_planner: nan")
                send('{"type": "steps", "id": %d, "steps": [{"kind": "wait", "duration": NaN}]}' % msg["id"])
                continue
            if MODE == "wrong_id":
                tp.log("fault_planner: wrong_id")
                send(json.dumps({"type": "done", "id": msg["id"] - 1}))
                continue
        send(json.dumps(tp._answer(planner, msg)))


main()
