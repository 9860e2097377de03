"""A trilimb external planner in Python: the protocol's client side, standard library only.

The bench starts your program and talks to it over standard input and output, one JSON
object per line (docs/reference/external-protocol.md). Subclass `Planner`, answer
`solve` and `next` (and `swing`, if you ask for swing ticks), and call `run(planner)`:

    import trilimb_planner as tp

    class Hold(tp.Planner):
        def next(self, obs):
            return tp.DONE

    tp.run(Hold())

`Model` gives forward kinematics of the robot the bench sends in its hello, and a small
inverse kinematics for one leg, so a planner needs nothing but this file.

Write diagnostics to standard error (`log`): standard output carries the protocol only.
The bench keeps standard error in the run's log (an MCAP attachment).
"""

import json
import math
import sys

PROTOCOL = 1

DONE = {"type": "done"}


def failed(reason):
    """The answer to `next` or `swing` of a planner that gives up."""
    return {"type": "failed", "reason": str(reason)}


def log(*parts):
    """A line on standard error (kept with the run's log)."""
    print(*parts, file=sys.stderr, flush=True)


# Steps (the answer to `next` is a list of them).


def wait(duration):
    return {"kind": "wait", "duration": duration}


def shift(duration, by=None, unload=None, margin=None, centroid=False, pose=None, blend=None):
    """Move the body: by a vector (m), `unload` a limb (the centre of mass `margin` m past
    the line through the other holding cups), over the `centroid` of the holding cups, or
    to a `pose` ({"xyz": [...], "wxyz": [...]})."""
    s = {"kind": "shift", "duration": duration}
    for key, value in (("by", by), ("unload", unload), ("margin", margin), ("pose", pose), ("blend", blend)):
        if value is not None:
            s[key] = value
    if centroid:
        s["centroid"] = True
    return s


def release(limb):
    return {"kind": "release", "limb": limb}


def swing_joints(limb, waypoints, duration, settle_tolerance=None, settle_timeout=None):
    """Carry a free limb through joint waypoints [[yaw, pitch, knee], ...] (rad), after the
    joints commanded when the swing starts."""
    s = {"kind": "swing", "limb": limb, "duration": duration, "joints": [list(w) for w in waypoints]}
    if settle_tolerance is not None:
        s["settle"] = {"tolerance": settle_tolerance}
        if settle_timeout is not None:
            s["settle"]["timeout"] = settle_timeout
    return s


def swing_ankle(limb, by, lift, duration):
    """Lift a free cup by `lift` (m) along the surface normal, carry its ankle by `by` (m,
    world), lower it."""
    return {"kind": "swing", "limb": limb, "duration": duration, "ankle_by": list(by), "lift": lift}


def attach(limb, timeout, target=None):
    s = {"kind": "attach", "limb": limb, "timeout": timeout}
    if target is not None:
        s["target"] = list(target)
    return s


# Small vector and rotation helpers (lists of floats).


def add(a, b):
    return [x + y for x, y in zip(a, b)]


def sub(a, b):
    return [x - y for x, y in zip(a, b)]


def scale(a, k):
    return [x * k for x in a]


def norm(a):
    return math.sqrt(sum(x * x for x in a))


def quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return [
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ]


def quat_rotate(q, v):
    w, x, y, z = q
    p = quat_mul(quat_mul(q, [0.0] + list(v)), [w, -x, -y, -z])
    return p[1:]


def axis_angle(axis, angle):
    s = math.sin(angle / 2.0)
    return [math.cos(angle / 2.0), axis[0] * s, axis[1] * s, axis[2] * s]


class Frame:
    """A rigid transform: position (m) and unit quaternion (w, x, y, z)."""

    def __init__(self, xyz, wxyz):
        self.xyz = list(xyz)
        self.wxyz = list(wxyz)

    @staticmethod
    def of(pose):
        return Frame(pose["xyz"], pose["wxyz"])

    def __mul__(self, other):
        return Frame(add(self.xyz, quat_rotate(self.wxyz, other.xyz)), quat_mul(self.wxyz, other.wxyz))

    def apply(self, point):
        return add(self.xyz, quat_rotate(self.wxyz, point))


class Model:
    """The robot of the bench's hello: forward kinematics and a leg IK of one's own."""

    def __init__(self, msg):
        self.joints = msg["joints"]
        self.root = msg["root"]
        self.limbs = {l["name"]: l for l in msg["limbs"]}
        self.face_offset = msg["cup_face_offset"]

    def forward(self, base, q):
        """World frames of every link for a base pose and joint angles (model order)."""
        frames = {self.root: Frame.of(base) if isinstance(base, dict) else base}
        for j, angle in zip(self.joints, q):
            origin = Frame.of(j["origin"])
            turn = Frame([0.0, 0.0, 0.0], axis_angle(j["axis"], angle))
            frames[j["child"]] = frames[j["parent"]] * origin * turn
        return frames

    def cup_face(self, base, q, limb):
        """The face centre of a limb's cup (m, world)."""
        cup = self.forward(base, q)[self.limbs[limb]["cup_link"]]
        return cup.apply([self.face_offset, 0.0, 0.0])

    def limits(self, limb):
        return [(self.joints[j]["lower"], self.joints[j]["upper"]) for j in self.limbs[limb]["worm"]]

    def face_ik(self, base, q, limb, goal, iterations=50, tolerance=1e-5, damping=1e-3):
        """Worm angles (yaw, pitch, knee) that put the limb's cup face on `goal`, by damped
        least squares on a numerical Jacobian, from `q` (its ankle angles kept), within the
        joint limits. Returns (angles, remaining distance in m)."""
        worm = self.limbs[limb]["worm"]
        q = list(q)
        lim = self.limits(limb)
        h = 1e-6
        for _ in range(iterations):
            face = self.cup_face(base, q, limb)
            err = sub(goal, face)
            if norm(err) < tolerance:
                break
            jac = []
            for j in worm:
                dq = list(q)
                dq[j] += h
                jac.append(scale(sub(self.cup_face(base, dq, limb), face), 1.0 / h))
            # (J^T J + damping I) dx = J^T err, J is 3x3 (columns: the joints).
            a = [[sum(jac[r][k] * jac[c][k] for k in range(3)) + (damping if r == c else 0.0) for c in range(3)] for r in range(3)]
            b = [sum(jac[r][k] * err[k] for k in range(3)) for r in range(3)]
            dx = solve3(a, b)
            for n, j in enumerate(worm):
                q[j] = min(max(q[j] + dx[n], lim[n][0]), lim[n][1])
        return [q[j] for j in worm], norm(sub(goal, self.cup_face(base, q, limb)))


def solve3(a, b):
    """x with a x = b for a 3x3 matrix (Cramer's rule)."""

    def det(m):
        return (
            m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
        )

    d = det(a)
    if abs(d) < 1e-18:
        return [0.0, 0.0, 0.0]
    out = []
    for c in range(3):
        m = [row[:] for row in a]
        for r in range(3):
            m[r][c] = b[r]
        out.append(det(m) / d)
    return out


class Planner:
    """Override what you need. `self.hello` is the bench's hello, `self.model` its robot,
    `self.task` its task (reach, climb, steps) once `start` has run."""

    name = "python"
    #: Ask for a `swing` message every control tick of your swings.
    swing_ticks = False

    def start(self, hello):
        """Called with the bench's hello before anything else."""

    def solve(self, obs):
        """Check the task: return (status, detail), status one of exact, approximate,
        timeout, infeasible."""
        return "exact", ""

    def next(self, obs):
        """Return a list of steps, DONE or failed(reason)."""
        return DONE

    def swing(self, obs, swing):
        """Return {"rate": r} (optionally with "offset": [yaw, pitch, knee] rad), "replan"
        or failed(reason)."""
        return {"rate": 1.0}


def _answer(planner, msg):
    kind, mid = msg["type"], msg["id"]
    if kind == "hello":
        planner.hello = msg
        planner.model = Model(msg["model"])
        planner.task = msg["task"]
        planner.start(msg)
        return {"type": "hello", "id": mid, "protocol": PROTOCOL, "name": planner.name, "swing_ticks": planner.swing_ticks}
    if kind == "solve":
        status, detail = planner.solve(msg["observation"])
        return {"type": "solution", "id": mid, "status": status, "detail": detail}
    if kind == "next":
        out = planner.next(msg["observation"])
        if isinstance(out, list):
            out = {"type": "steps", "steps": out}
        work = getattr(planner, "work_seconds", None)
        if work is not None and out.get("type") == "steps":
            out["work"] = {"seconds": work}
        return dict(out, id=mid)
    if kind == "swing":
        out = planner.swing(msg["observation"], msg["swing"])
        if out == "replan":
            out = {"type": "replan"}
        elif "type" not in out:
            out = dict(out, type="follow")
        return dict(out, id=mid)
    raise ValueError("unknown message type %r" % kind)


def run(planner, stdin=None, stdout=None):
    """Answers the bench's messages until it says `end` or closes the input."""
    stdin = stdin or sys.stdin
    stdout = stdout or sys.stdout
    for line in stdin:
        if not line.strip():
            continue
        msg = json.loads(line)
        if msg["type"] == "end":
            return
        if msg["type"] == "hello" and msg["protocol"] != PROTOCOL:
            log("trilimb_planner: the bench speaks protocol %s, this client %s" % (msg["protocol"], PROTOCOL))
        answer = _answer(planner, msg)
        stdout.write(json.dumps(answer, allow_nan=False) + "\n")
        stdout.flush()
