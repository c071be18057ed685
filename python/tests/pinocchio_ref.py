#!/usr/bin/env python3
"""Reference rigid-body dynamics from Pinocchio, for the tests of the Rust
dynamics (RNEA, CRBA, ABA) of serial arms read from URDF.

    pinocchio_ref.py --urdf PATH [--lock NAME=VALUE ...] [--gravity G]
                     --samples N --seed S --out FILE.json

The model is Pinocchio's fixed-base model of the URDF (fixed joints merged,
as buildModelFromUrdf does), with each --lock joint held at VALUE by
buildReducedModel (the locked joint's subtree is merged into its parent
body, with the other joints of the reference configuration at zero).
Gravity is (0, 0, -G), G = 9.81 unless given.

Coordinates in the JSON are one number per joint (nv of them, in model
order): the angle of a revolute joint, bounded or not, the displacement of a
prismatic one. Pinocchio's unbounded (URDF continuous) joints have two
configuration numbers (cos, sin); the conversion is done here.

Sample k draws, from numpy's default_rng(seed), q then v then a then tau,
each a vector over the joints: q uniform in the joint's limits ([-pi, pi]
for a continuous joint or one without finite limits, [-1, 1] m for a
prismatic one without), v in [-2, 2], a in [-5, 5], tau in [-10, 10]. For
each it writes M (crba, both triangles), g (computeGeneralizedGravity),
c = nonLinearEffects(q, v) - g (the Coriolis and centrifugal torque
C(q, v) v), aba(q, v, tau) and rnea(q, v, a). Besides those the JSON has
"parents" (each joint's parent as an index into joint_names, -1 for the
fixed base), "joint_types", "locked", "q_range" and the URDF's sha256.

Bad input ends it with status 2 and a one-line message on stderr.
export_model.py (scripts/pinocchio-bench/) imports load_model from here.
"""

import argparse
import hashlib
import json
import math
import os
import sys
import tempfile

import numpy as np
import pinocchio as pin

PROG = "pinocchio_ref.py"

# Pinocchio's joint models with one degree of freedom, by shortname():
# (kind, axis or None for an arbitrary axis read from the model).
REVOLUTE = {"JointModelRX": "x", "JointModelRY": "y", "JointModelRZ": "z",
            "JointModelRevoluteUnaligned": None}
UNBOUNDED = {"JointModelRUBX": "x", "JointModelRUBY": "y",
             "JointModelRUBZ": "z",
             "JointModelRevoluteUnboundedUnaligned": None}
PRISMATIC = {"JointModelPX": "x", "JointModelPY": "y", "JointModelPZ": "z",
             "JointModelPrismaticUnaligned": None}


class InputError(Exception):
    """Bad input: reported as one line, exit status 2."""


def joint_kind(jmodel):
    """("revolute" | "unbounded" | "prismatic", "x" | "y" | "z" | None)."""
    name = jmodel.shortname()
    for kind, table in (("revolute", REVOLUTE), ("unbounded", UNBOUNDED),
                        ("prismatic", PRISMATIC)):
        if name in table:
            return kind, table[name]
    raise InputError(f"joint model {name} is not a 1-DoF revolute or "
                     "prismatic joint (not supported)")


def joint_axis(jmodel):
    """The unit axis of a 1-DoF joint, in its own frame."""
    kind, axis = joint_kind(jmodel)
    if axis is not None:
        return np.eye(3)["xyz".index(axis)]
    return np.array(jmodel.extract().axis, dtype=float)


def check_joints(model):
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nv != 1:
            raise InputError(f"joint {model.names[j]} ({jm.shortname()}) has "
                             f"{jm.nv} degrees of freedom; only 1-DoF joints "
                             "are supported")
        joint_kind(jm)


def to_config(model, x):
    """Pinocchio's configuration (nq) from one coordinate per joint (nv)."""
    x = np.asarray(x, dtype=float)
    q = np.zeros(model.nq)
    for j in range(1, model.njoints):
        jm = model.joints[j]
        kind, _ = joint_kind(jm)
        t = x[jm.idx_v]
        if kind == "unbounded":
            q[jm.idx_q] = math.cos(t)
            q[jm.idx_q + 1] = math.sin(t)
        else:
            q[jm.idx_q] = t
    return q


def sample_ranges(model):
    """Per joint (in model order) the (low, high) that q is drawn from."""
    lo, hi = [], []
    for j in range(1, model.njoints):
        jm = model.joints[j]
        kind, _ = joint_kind(jm)
        if kind == "unbounded":
            a, b = -math.pi, math.pi
        else:
            a = float(model.lowerPositionLimit[jm.idx_q])
            b = float(model.upperPositionLimit[jm.idx_q])
            if not (math.isfinite(a) and math.isfinite(b) and a < b):
                a, b = ((-math.pi, math.pi) if kind == "revolute"
                        else (-1.0, 1.0))
        lo.append(a)
        hi.append(b)
    return np.array(lo), np.array(hi)


def parse_locks(items, flag="--lock"):
    locks = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise InputError(f"{flag} {item!r}: expected NAME=VALUE")
        try:
            v = float(value)
        except ValueError:
            raise InputError(f"{flag} {item!r}: {value!r} is not a number")
        if not math.isfinite(v):
            raise InputError(f"{flag} {item!r}: value is not finite")
        if name in locks:
            raise InputError(f"{flag}: joint {name} given twice")
        locks[name] = v
    return locks


def add_model_args(parser):
    """The --urdf, --lock and --gravity options, shared with export_model.py."""
    parser.add_argument("--urdf", required=True, help="URDF file")
    parser.add_argument("--lock", action="append", metavar="NAME=VALUE",
                        help="hold joint NAME at VALUE (rad or m); repeatable")
    parser.add_argument("--gravity", type=float, default=9.81, metavar="G",
                        help="gravity (0, 0, -G), m/s^2 (default 9.81)")
    parser.add_argument("--mass-scale", action="append", metavar="NAME=S",
                        help="scale the mass and rotational inertia of the "
                             "body joint NAME moves by S; repeatable")


def load_model(args):
    """The (reduced) fixed-base model for the parsed --urdf/--lock/--gravity,
    and the locks as {name: value}."""
    path = args.urdf
    if not os.path.isfile(path):
        raise InputError(f"--urdf {path}: no such file")
    if not math.isfinite(args.gravity):
        raise InputError("--gravity: not finite")
    locks = parse_locks(args.lock)
    # urdfdom prints its parse errors to the C stderr itself: keep them
    # back, and pass them on only if the parse succeeded (as warnings).
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as err:
        os.dup2(err.fileno(), 2)
        try:
            full = pin.buildModelFromUrdf(path)
        except Exception as e:  # Pinocchio raises ValueError/RuntimeError
            msg = " ".join(str(e).split())
            raise InputError(f"--urdf {path}: Pinocchio cannot read it: {msg}")
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        err.seek(0)
        sys.stderr.write(err.read().decode(errors="replace"))
    check_joints(full)
    ids = []
    ref = np.zeros(full.nv)
    for name, value in locks.items():
        if not full.existJointName(name):
            raise InputError(f"--lock {name}: no movable joint of that name "
                             f"(joints: {', '.join(full.names[1:])})")
        j = full.getJointId(name)
        jm = full.joints[j]
        kind, _ = joint_kind(jm)
        if kind != "unbounded":
            a = full.lowerPositionLimit[jm.idx_q]
            b = full.upperPositionLimit[jm.idx_q]
            if a < b and not a <= value <= b:
                raise InputError(f"--lock {name}={value}: outside the joint's "
                                 f"limits [{a}, {b}]")
        ids.append(j)
        ref[jm.idx_v] = value
    if ids:
        model = pin.buildReducedModel(full, sorted(ids), to_config(full, ref))
    else:
        model = full
    if model.nv == 0:
        raise InputError("no movable joint left")
    model.gravity.linear = np.array([0.0, 0.0, -args.gravity])
    for name, s in parse_locks(getattr(args, "mass_scale", None), "--mass-scale").items():
        if not model.existJointName(name):
            raise InputError(f"--mass-scale {name}: no movable joint of that name")
        j = model.getJointId(name)
        body = model.inertias[j]
        model.inertias[j] = pin.Inertia(s * body.mass, body.lever, s * body.inertia)
    return model, locks


def is_serial_chain(model):
    return all(model.parents[j] == j - 1 for j in range(1, model.njoints))


def full_mass_matrix(model, data, q):
    # crba fills only the upper triangle.
    m = np.triu(pin.crba(model, data, q))
    return m + np.triu(m, 1).T


def compute(model, data, x, v, a, tau):
    """The reference values at one state, as numpy arrays (copies: Pinocchio
    returns views into data, which the next call overwrites)."""
    q = to_config(model, x)
    M = full_mass_matrix(model, data, q).copy()
    g = pin.computeGeneralizedGravity(model, data, q).copy()
    nle = pin.nonLinearEffects(model, data, q, v).copy()
    ddq = pin.aba(model, data, q, v, tau).copy()
    tau_id = pin.rnea(model, data, q, v, a).copy()
    return {"M": M, "g": g, "c": nle - g, "aba": ddq, "rnea": tau_id}


class Parser(argparse.ArgumentParser):
    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        sys.exit(2)


def main(argv=None):
    p = Parser(prog=PROG, description=__doc__.split("\n\n")[0])
    add_model_args(p)
    p.add_argument("--samples", type=int, required=True, metavar="N")
    p.add_argument("--seed", type=int, required=True, metavar="S")
    p.add_argument("--out", required=True, metavar="FILE.json")
    args = p.parse_args(argv)
    try:
        if args.samples < 1:
            raise InputError("--samples: must be at least 1")
        if args.seed < 0:
            raise InputError("--seed: must be non-negative")
        model, locks = load_model(args)
        if not is_serial_chain(model):
            print(f"{PROG}: warning: the model is not a serial chain "
                  f"(parents {list(model.parents)[1:]})", file=sys.stderr)
        data = model.createData()
        lo, hi = sample_ranges(model)
        rng = np.random.default_rng(args.seed)
        nv = model.nv
        samples = []
        for _ in range(args.samples):
            x = rng.uniform(lo, hi)
            v = rng.uniform(-2.0, 2.0, nv)
            a = rng.uniform(-5.0, 5.0, nv)
            tau = rng.uniform(-10.0, 10.0, nv)
            r = compute(model, data, x, v, a, tau)
            s = {"q": x, "v": v, "a": a, "tau": tau, **r}
            samples.append({k: val.tolist() for k, val in s.items()})
        with open(args.urdf, "rb") as f:
            digest = hashlib.sha256(f.read()).hexdigest()
        out = {
            "pinocchio_version": pin.__version__,
            "urdf": args.urdf,
            "urdf_sha256": digest,
            "gravity": args.gravity,
            "locked": locks,
            "seed": args.seed,
            "joint_names": list(model.names)[1:],
            "joint_types": [joint_kind(model.joints[j])[0]
                            for j in range(1, model.njoints)],
            "parents": [int(model.parents[j]) - 1
                        for j in range(1, model.njoints)],
            "q_range": [lo.tolist(), hi.tolist()],
            "nv": nv,
            "samples": samples,
        }
        text = json.dumps(out, allow_nan=False)
    except InputError as e:
        sys.stderr.write(f"{PROG}: error: {e}\n")
        return 2
    except ValueError as e:  # NaN/inf in the results
        sys.stderr.write(f"{PROG}: error: {' '.join(str(e).split())}\n")
        return 1
    try:
        with open(args.out, "w") as f:
            f.write(text)
            f.write("\n")
    except OSError as e:
        sys.stderr.write(f"{PROG}: error: --out {args.out}: {e.strerror}\n")
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
