#!/usr/bin/env python3
"""The paper's PD with gravity compensation, eqs. (9)-(10), as an external
controller of an npd-rt loop:

    tau_j = k_pj e_j - k_dj dq_j + g_j(q),   e = q_d - q

Gains, target and gravity model come from the run's config (NPD_CONFIG):
`[controller] kp, kd` when it is a PD config, else `--kp/--kd`, else the
paper's Table 1 PD gains. G(q) is the paper's closed form, or, for an arm
given by `[robot] urdf`, Pinocchio's RNEA on that URDF (PyPI `pin`, in the
tests' virtual environment), with `[robot] fixed_joints` (and, with
`hold_off_chain`, every joint off the chain) held. Run it with

    npd run configs/paper-pd.toml --controller-cmd "python3 python/examples/pd_gravity.py"
    npd run configs/panda-pd.toml --controller-cmd "python3 python/examples/pd_gravity.py"
"""

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from npd_rt import Loop, LoopError, gravity  # noqa: E402

TABLE_1_PD = {"kp": [460.0, 115.0], "kd": [160.0, 28.0]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kp", type=float, nargs=2, help="k_p per joint")
    ap.add_argument("--kd", type=float, nargs=2, help="k_d per joint")
    args = ap.parse_args()

    try:
        loop = Loop.from_env()
    except LoopError as e:
        # Bad input (the environment): one line, exit status 2, as npd's own.
        print(f"pd_gravity: error: {e}", file=sys.stderr)
        sys.exit(2)
    cfg = loop.config
    ctl = cfg.get("controller", {})
    own = ctl if ctl.get("kind") == "pd" else TABLE_1_PD
    kp = args.kp or own["kp"]
    kd = args.kd or own["kd"]
    target = cfg["target"]["q_rad"]
    if "urdf" in cfg["robot"]:
        G = urdf_gravity(cfg["robot"], Path(loop.config_path).parent)
    else:
        model = ctl.get("gravity_model") or cfg["robot"]
        masses, lengths, g = model["masses_kg"], model["lengths_m"], model["gravity_mps2"]

        def G(q):
            return gravity(q, masses, lengths, g)
    print(f"pd_gravity: run {loop.run_id}, {loop.mode}, kp={kp} kd={kd} target={target}")

    with loop:
        for s in loop.states():
            q, dq, joints = s.q, s.dq, range(s.dof)
            e = [target[j] - q[j] for j in joints]
            gq = G(q)
            # The order of operations of docs/laws.md (pd_torque in crates/control/src/laws.rs).
            tau = [kp[j] * e[j] - kd[j] * dq[j] + gq[j] for j in joints]
            loop.send(tau, kp=kp, kd=kd, e=e)
    print(f"pd_gravity: answered {loop.answered} states, skipped {loop.skipped}, ended by {loop.ended_by}")


def urdf_gravity(robot, folder):
    """G(q) by Pinocchio on the URDF of `[robot]`, the held joints locked."""
    import numpy as np
    import pinocchio as pin

    full = pin.buildModelFromUrdf(str(folder / robot["urdf"]))
    held = held_joints(full, robot)
    ref = pin.neutral(full)
    for name, value in held.items():
        joint = full.joints[full.getJointId(name)]
        if joint.nq == 1:
            ref[joint.idx_q] = value
        else:  # a continuous joint: the cos and sin of its angle
            ref[joint.idx_q:joint.idx_q + 2] = [math.cos(value), math.sin(value)]
    model = pin.buildReducedModel(full, [full.getJointId(n) for n in held], ref)
    model.gravity.linear = np.array([0.0, 0.0, -float(robot.get("gravity_mps2", 9.81))])
    data = model.createData()
    return lambda q: pin.computeGeneralizedGravity(model, data, np.array(q)).tolist()


def held_joints(full, robot):
    """The joints `[robot]` holds and where: `fixed_joints`, and with
    `hold_off_chain` every other joint off the path to `tip_link`, at 0 or at
    the end of its limits nearest 0 (docs/dynamics.md)."""
    import pinocchio as pin

    held = dict(robot.get("fixed_joints", {}))
    if robot.get("hold_off_chain"):
        # The link's frame: a joint's frame may have its name too.
        tip = full.frames[full.getFrameId(robot["tip_link"], pin.BODY)].parentJoint
        path = set(full.supports[tip])
        for jid in range(1, full.njoints):
            name, joint = full.names[jid], full.joints[jid]
            if jid in path or name in held:
                continue
            lo = full.lowerPositionLimit[joint.idx_q]
            hi = full.upperPositionLimit[joint.idx_q]
            held[name] = min(max(0.0, lo), hi) if joint.nq == 1 and lo < hi else 0.0
    return held


if __name__ == "__main__":
    main()
