#!/usr/bin/env python3
"""Writes Pinocchio's (reduced) model of a URDF as plain text for bench.cpp,
which builds the same pinocchio::Model with addJoint/appendBodyToJoint
(Pinocchio's C++ URDF parser is not used: see README.md). With --check, it
instead compares what bench printed at its check state with Pinocchio's
Python values there.

    export_model.py --urdf PATH [--lock NAME=VALUE ...] [--gravity G] --out MODEL.txt
    export_model.py --urdf PATH [--lock NAME=VALUE ...] [--gravity G] --check BENCH.json [--tol T]

The --urdf/--lock/--gravity handling is python/tests/pinocchio_ref.py's.

The text format, whitespace-separated, one record a line:
    npd-pinocchio-model 1
    name NAME
    gravity GX GY GZ
    njoints N
    joint NAME TYPE PARENT AX AY AZ R00 R01 R02 R10 .. R22 TX TY TZ
          MASS CX CY CZ IXX IXY IXZ IYY IYZ IZZ LO HI      (one line)
    check_q|check_v|check_a|check_tau X1 .. XN
TYPE is one of RX RY RZ RU (revolute about x, y, z, the axis AX AY AZ),
RUBX RUBY RUBZ RUBU (unbounded revolute, i.e. URDF continuous), PX PY PZ PU
(prismatic). PARENT is the parent joint's index, 0 for the fixed base,
joints being numbered from 1 in file order. R, T: the joint's placement in
its parent joint's frame (rotation row-major, translation). MASS, C (the
centre of mass in the joint frame) and I (the rotational inertia about the
centre of mass, in the joint frame's axes): the body's inertia. LO HI: the
range random states are drawn from (pinocchio_ref.sample_ranges). The check
state is one coordinate per joint, as in pinocchio_ref.py.
"""

import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                "..", "..", "python", "tests"))
import pinocchio_ref as ref  # noqa: E402

PROG = "export_model.py"
CHECK_SEED = 20240601

TYPE_CODES = {
    "JointModelRX": "RX", "JointModelRY": "RY", "JointModelRZ": "RZ",
    "JointModelRevoluteUnaligned": "RU",
    "JointModelRUBX": "RUBX", "JointModelRUBY": "RUBY",
    "JointModelRUBZ": "RUBZ",
    "JointModelRevoluteUnboundedUnaligned": "RUBU",
    "JointModelPX": "PX", "JointModelPY": "PY", "JointModelPZ": "PZ",
    "JointModelPrismaticUnaligned": "PU",
}


def f(x):
    return repr(float(x))  # round-trips through strtod


def check_state(model):
    lo, hi = ref.sample_ranges(model)
    rng = np.random.default_rng(CHECK_SEED)
    nv = model.nv
    return {"q": rng.uniform(lo, hi), "v": rng.uniform(-2.0, 2.0, nv),
            "a": rng.uniform(-5.0, 5.0, nv),
            "tau": rng.uniform(-10.0, 10.0, nv)}


def export(model, name, out):
    lo, hi = ref.sample_ranges(model)
    lines = ["npd-pinocchio-model 1", f"name {name}",
             "gravity " + " ".join(f(x) for x in model.gravity.linear),
             f"njoints {model.njoints - 1}"]
    for j in range(1, model.njoints):
        jm = model.joints[j]
        jname = model.names[j]
        if not jname or any(c.isspace() for c in jname):
            raise ref.InputError(f"joint name {jname!r} has white space")
        code = TYPE_CODES[jm.shortname()]
        axis = ref.joint_axis(jm)
        pl = model.jointPlacements[j]
        Y = model.inertias[j]
        I = Y.inertia
        fields = ([jname, code, str(model.parents[j])]
                  + [f(x) for x in axis]
                  + [f(x) for x in pl.rotation.reshape(-1)]  # row-major
                  + [f(x) for x in pl.translation]
                  + [f(Y.mass)] + [f(x) for x in Y.lever]
                  + [f(I[0, 0]), f(I[0, 1]), f(I[0, 2]),
                     f(I[1, 1]), f(I[1, 2]), f(I[2, 2])]
                  + [f(lo[j - 1]), f(hi[j - 1])])
        lines.append("joint " + " ".join(fields))
    for key, val in check_state(model).items():
        lines.append(f"check_{key} " + " ".join(f(x) for x in val))
    with open(out, "w") as fh:
        fh.write("\n".join(lines) + "\n")


def compare(model, path, tol):
    """0 if bench's values at its check state match Python's within tol
    (relative to the largest magnitude of each quantity, at least 1)."""
    with open(path) as fh:
        top = json.load(fh)
    got = top["check"]
    data = model.createData()
    x, v, a, tau = (np.array(got[k]) for k in ("q", "v", "a", "tau"))
    want = ref.compute(model, data, x, v, a, tau)
    # The state bench used must be the one exported (it echoes it).
    st = check_state(model)
    worst = max(float(np.abs(np.array(got[k]) - st[k]).max())
                for k in ("q", "v", "a", "tau"))
    ok = worst == 0.0
    report = []
    want["M_world"] = want["M"]  # bench's WORLD-convention crba and aba
    want["aba_world"] = want["aba"]
    for key in ("M", "g", "c", "aba", "rnea", "M_world", "aba_world"):
        w = np.array(want[key])
        g = np.array(got[key])
        if g.shape != w.shape:
            print(f"{PROG}: {key}: shape {g.shape}, Python's {w.shape}",
                  file=sys.stderr)
            return 1
        err = float(np.abs(g - w).max())
        scale = max(1.0, float(np.abs(w).max()))
        report.append(f"{key} {err:.1e}")
        ok = ok and err <= tol * scale
    print(f"{PROG}: {top.get('name', path)}: C++ vs Python max |diff|: "
          + ", ".join(report) + f" (state echo {worst:.1e}; tol {tol:g} "
          "x max(1, |value|)): " + ("ok" if ok else "MISMATCH"),
          file=sys.stderr)
    return 0 if ok else 1


def main(argv=None):
    p = ref.Parser(prog=PROG, description=__doc__.split("\n\n")[0])
    ref.add_model_args(p)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--out", metavar="MODEL.txt")
    g.add_argument("--check", metavar="BENCH.json")
    p.add_argument("--tol", type=float, default=1e-12)
    p.add_argument("--name", help="model name in the file (default: the "
                   "URDF's file name without .urdf)")
    args = p.parse_args(argv)
    try:
        model, _ = ref.load_model(args)
        if not ref.is_serial_chain(model):
            print(f"{PROG}: warning: the model is not a serial chain",
                  file=sys.stderr)
        if args.out:
            name = args.name or os.path.basename(args.urdf).removesuffix(
                ".urdf")
            export(model, name, args.out)
            return 0
        return compare(model, args.check, args.tol)
    except ref.InputError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except (OSError, ValueError, KeyError) as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
