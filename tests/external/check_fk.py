#!/usr/bin/env python3
"""Reads the messages a bench sent (one JSON object a line, as `fault_planner.py record`
keeps them) and prints, as JSON, the largest distance (m) between each cup face the
bench observed and the face the Python client's forward kinematics puts at the
observation's base pose and joint angles, over every observation: the client's model
checked against the simulation."""

import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "clients", "python"))

import trilimb_planner as tp  # noqa: E402

model = None
worst = 0.0
faces = 0
for line in sys.stdin:
    msg = json.loads(line)
    if msg["type"] == "hello":
        model = tp.Model(msg["model"])
    obs = msg.get("observation")
    if obs is None:
        continue
    for cup in obs["cups"]:
        face = model.cup_face(obs["base"], obs["q"], cup["limb"])
        worst = max(worst, tp.norm(tp.sub(face, cup["face"])))
        faces += 1
print(json.dumps({"faces": faces, "worst": worst}))
