"""The QP of ``cartesian_qp`` (eq. 25): the harness's compiled active-set solver against proxsuite.

Prints one JSON object on stdout, every time the median of ``--repeat`` runs, per QP
(= per simulation and control step), in µs:

- ``law_us``: the whole control law of ``cartesian_qp`` (kernel: set-up and solve) at states
  ``far`` from every limit (no constraint active: the unconstrained minimum is the solution)
  and ``near`` joint 4's upper limit, moving towards it (the velocity damper binds: the
  active-set method runs, warm-started from the previous step's active set), and
  ``cartesian_ct``'s law at the ``far`` states, for reference;
- ``proxsuite_us``: proxsuite 0.8's dense solver (absolute tolerance 1e-6) on the very same
  QPs, the first ``--prox-nsim`` of them (written out in NumPy by
  ``controllers.cartesian_qp.qp_problem``), ``far`` and ``near``: ``cold`` (a fresh QP,
  ``init`` + ``solve``), ``warm`` (``update`` + ``solve`` warm-started from the previous
  solution, the problem moved by one control step's worth), and ``batch`` (``BatchQP`` and
  ``solve_in_parallel`` on one thread);
- ``max_disagreement``: the largest |u_ours − u_proxsuite| [rad/s²] over the ``near`` QPs;
- ``nsim``, ``repeats``, ``proxsuite_version``.

    python3 benchmarks/qp_cost.py [--nsim 768] [--prox-nsim 64] [--repeat 7]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import numpy as np
import proxsuite

from controllers import CartesianComputedTorque, CartesianQP
from controllers.cartesian_qp import qp_problem
from harness.robot.kinematics import kinematics_at
from harness.robot.model import load_robot

EPS = 1e-6  # proxsuite's absolute tolerance (the harness's solver is exact to 1e-9 on C u − d)


def _states(robot, n: int, near: bool, rng: np.random.Generator):
    """Configurations and velocities: random within 0.3 rad of no limit (``far``), or joint 4
    within 2 cm·rad of its upper limit and moving towards it (``near``); and targets."""
    limits = robot.joint_limits()
    lower, upper = np.asarray(limits.q_lower) + 0.3, np.asarray(limits.q_upper) - 0.3
    q = rng.uniform(lower, upper, size=(n, robot.nv))
    v = rng.normal(scale=0.05, size=q.shape)
    target = q + rng.normal(scale=0.01, size=q.shape)
    if near:
        q[:, 3] = limits.q_upper[3] - rng.uniform(0.001, 0.02, n)
        v[:, 3] = rng.uniform(0.2, 0.6, n)
        target[:, 3] = limits.q_upper[3] + 0.3
    return q, v, target


def _time(call, repeat: int, per: int) -> float:
    """Median seconds of ``call`` over ``repeat`` runs, divided by ``per``."""
    runs = []
    for _ in range(repeat):
        start = time.perf_counter()
        call()
        runs.append(time.perf_counter() - start)
    return statistics.median(runs) / per


def _proxsuite(H, g, C, d, repeat: int) -> tuple[dict[str, float], np.ndarray]:
    n, nv = g.shape
    m = C.shape[1]
    upper = np.full(m, 1e20)

    def fresh(s: int):
        qp = proxsuite.proxqp.dense.QP(nv, 0, m)
        qp.settings.eps_abs = EPS
        qp.settings.eps_rel = 0.0
        qp.init(H[s], g[s], None, None, C[s], d[s], upper)
        return qp

    def cold() -> None:
        for s in range(n):
            fresh(s).solve()

    qps = [fresh(s) for s in range(n)]
    for qp in qps:
        qp.solve()
        qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
    solution = np.array([qp.results.x for qp in qps])
    moved = g * (1.0 + 1e-3)  # the next control step's problem, a little different

    def warm() -> None:
        for s, qp in enumerate(qps):
            qp.update(H[s], moved[s], None, None, C[s], d[s], upper)
            qp.solve()

    def batch() -> None:
        qps_batch = proxsuite.proxqp.dense.BatchQP(n)
        for s in range(n):
            qp = qps_batch.init_qp_in_place(nv, 0, m)
            qp.settings.eps_abs = EPS
            qp.settings.eps_rel = 0.0
            qp.init(H[s], g[s], None, None, C[s], d[s], upper)
        proxsuite.proxqp.dense.solve_in_parallel(qps=qps_batch, num_threads=1)

    return {
        "cold": _time(cold, repeat, n),
        "warm": _time(warm, repeat, n),
        "batch": _time(batch, repeat, n),
    }, solution


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--nsim", type=int, default=768, help="QPs (simulations) per batch")
    parser.add_argument("--prox-nsim", type=int, default=64, help="of them, the QPs proxsuite solves")
    parser.add_argument("--repeat", type=int, default=7, help="repetitions; the median is kept")
    args = parser.parse_args(argv)

    robot = load_robot()
    model = robot.mujoco_model(0.001)
    rng = np.random.default_rng(0)
    law: dict[str, float] = {}
    prox: dict[str, dict[str, float]] = {}
    disagreement = 0.0
    for case in ("far", "near"):
        q, v, target = _states(robot, args.nsim, case == "near", rng)
        controller = CartesianQP(robot.nv, 500.0, posture_kp=100.0, limits=robot.joint_limits(), dt=0.001)
        controller.reset(target, kinematics_at(model, target, np.zeros_like(q)))
        kin = kinematics_at(model, q, v)
        tau = controller.torque(kin, q, v).copy()  # compiles, and warms the active sets
        law[case] = (
            _time(lambda c=controller, k=kin, q=q, v=v: c.torque(k, q, v), args.repeat, args.nsim) * 1e6
        )
        if case == "far":
            reference = CartesianComputedTorque(robot.nv, 500.0, posture_kp=100.0)
            reference.reset(target, kinematics_at(model, target, np.zeros_like(q)))
            reference.torque(kin, q, v)
            law["cartesian_ct_far"] = (
                _time(lambda r=reference, k=kin, q=q, v=v: r.torque(k, q, v), args.repeat, args.nsim) * 1e6
            )
        H, g, C, d = (a[: args.prox_nsim] for a in qp_problem(controller, kin, q, v))
        times, solution = _proxsuite(H, g, C, d, args.repeat)
        prox[case] = {key: value * 1e6 for key, value in times.items()}
        if case == "near":
            ours = np.linalg.solve(kin.M, (tau - kin.bias)[:, :, None])[: args.prox_nsim, :, 0]
            disagreement = float(np.abs(ours - solution).max())
    result = {
        "law_us": law,
        "proxsuite_us": prox,
        "max_disagreement": disagreement,
        "nsim": args.nsim,
        "prox_nsim": args.prox_nsim,
        "proxsuite_eps_abs": EPS,
        "repeats": args.repeat,
        "proxsuite_version": proxsuite.__version__,
    }
    json.dump(result, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
