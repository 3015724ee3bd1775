"""The two implementations of the arm protocol side by side: agreement and cost of one call.

    python benchmarks/bench_arm_models.py [--states 100] [--calls 1000] [--seed 27]

Loads ``data/robots/two_link.urdf`` through pinocchio (:class:`PinocchioArm`) and compares it
with the exact two-link model (:class:`TwoLinkArm`) at random states (angles in +-pi, speeds
~3 rad/s): the largest absolute differences of M, the bias forces F, the end-effector and its
Jacobian. Then times one evaluation of M + F + J (single state, the controller's and the
simulator's call) for both models, interleaved in one process, as medians over ``--calls``,
and the same for the three-link planar arm. Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from acmpc_lib.arm.pinocchio_arm import course_robot
from acmpc_lib.arm.robot import TwoLinkArm


def residuals(states: int, seed: int) -> dict[str, float]:
    """Largest |pinocchio - exact| over ``states`` random states."""
    exact, urdf = TwoLinkArm(), course_robot("two-link")
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (states, 2))
    dq = rng.normal(0.0, 3.0, (states, 2))
    u = rng.normal(0.0, 50.0, (states, 2))
    pairs = {"M": (urdf.mass_matrix(q), exact.mass_matrix(q)),
             "F": (urdf.bias(q, dq), exact.bias(q, dq)),
             "p": (urdf.forward_kinematics(q), exact.forward_kinematics(q)),
             "J": (urdf.jacobian(q), exact.jacobian(q)),
             "ddq": (urdf.forward_dynamics(q, dq, u), exact.forward_dynamics(q, dq, u))}
    return {k: float(np.max(np.abs(a - b))) for k, (a, b) in pairs.items()}


def timings(calls: int, seed: int) -> dict[str, float]:
    """Median microseconds of one M + F + J evaluation per model (interleaved calls)."""
    models = {"two_link_exact": TwoLinkArm(), "two_link_pinocchio": course_robot("two-link"),
              "three_link_pinocchio": course_robot("three-link-planar")}
    rng = np.random.default_rng(seed)
    times: dict[str, list[float]] = {k: [] for k in models}
    for _ in range(calls):
        for name, arm in models.items():
            q, dq = rng.uniform(-np.pi, np.pi, arm.n), rng.normal(0.0, 3.0, arm.n)
            t0 = time.perf_counter()
            arm.mass_matrix(q)
            arm.bias(q, dq)
            arm.jacobian(q)
            times[name].append(time.perf_counter() - t0)
    out = {f"{k}_us": 1e6 * float(np.median(v)) for k, v in times.items()}
    out["ratio_pinocchio_to_exact"] = out["two_link_pinocchio_us"] / out["two_link_exact_us"]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=100)
    parser.add_argument("--calls", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=27)
    args = parser.parse_args()
    print(json.dumps({"max_abs_difference": residuals(args.states, args.seed),
                      "M_F_J_median": timings(args.calls, args.seed)}, indent=1))


if __name__ == "__main__":
    main()
