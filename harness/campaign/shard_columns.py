"""The columns a shard writes beside the simulation's: the exact prediction's, the joint-limit
prediction's, and the traces table (``results/README.md`` lists every column)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from controllers import Controller
from harness.campaign import store
from harness.prediction.dynamics import PinocchioDynamics
from harness.prediction.exact import ExactPrediction
from harness.prediction.limits import locked_deviation, predict_with_limits, solve_locked_equilibrium
from harness.prediction.linear import predict_deviation
from harness.prediction.pinocchio_kinematics import PinocchioKinematics
from harness.scenario.model import AXES
from harness.simulation.lockstep import Timeline
from harness.stopwatch import Stopwatch

PREDICT_OK = "ok"
PREDICT_FAILED = "predict_failed"


def exact_columns(exact: ExactPrediction, dev_sim: np.ndarray, rot_sim: np.ndarray) -> dict[str, pa.Array]:
    """The episodes table's columns of the exact prediction, and the simulated rotation.

    ``pred_status`` is null for the episodes not predicted (self-colliding), ``ok`` or
    ``predict_failed``; the flags are null where there is no converged prediction.
    """
    status = np.where(exact.converged, PREDICT_OK, PREDICT_FAILED).astype(object)
    status[~exact.attempted] = None
    no_rest = ~exact.converged
    norm_exact = np.linalg.norm(exact.dev_world, axis=1)
    return {
        "q_pred": store.vectors(exact.q),
        "dev_pred_exact": store.vectors(exact.dev_world),
        "err_exact": pa.array(norm_exact - np.linalg.norm(dev_sim, axis=1), pa.float64()),
        "rot_sim": store.vectors(rot_sim),
        "rot_pred_exact": store.vectors(exact.rot_world),
        "pred_status": pa.array(status, pa.string()),
        "pred_joint_limit": pa.array(exact.joint_limit, pa.bool_(), mask=no_rest),
        "pred_stable": pa.array(exact.stable, pa.bool_(), mask=no_rest),
        "pred_residual": pa.array(exact.residual, pa.float64()),
        "pred_iterations": pa.array(exact.iterations, pa.int32()),
        "pred_time_constant": pa.array(exact.time_constant, pa.float64()),
    }


def episode_limit_columns(
    kinematics: PinocchioKinematics,
    controller: Controller,
    q_star: np.ndarray,
    force_world: np.ndarray,
    q_final: np.ndarray,
    dev_sim: np.ndarray,
    exact: ExactPrediction,
    apriori_linear: np.ndarray,
) -> dict[str, pa.Array]:
    """The episodes table's columns of joints at their limits (see
    :mod:`harness.prediction.limits`): which joints the simulation left at a limit
    (``limit_active``, null where there is no static state) and which the a-priori prediction
    locks (``pred_limit_active``), and the limit-aware predictions: a priori (exact, lock set
    predicted), online (exact, lock set measured, from the simulated rest) and linear (H_L f +
    G_L δq_l at the simulated rest, where a joint is at a limit), on the prediction's
    ``kinematics``."""
    sim_locked = kinematics.robot.limit_side(q_final)
    settled = np.isfinite(q_final).all(axis=1)
    held = settled & (sim_locked != 0).any(axis=1)
    apriori = predict_with_limits(controller, kinematics, q_star, force_world, exact)
    # Online: where nothing was held, the lock set is empty and the equilibrium the exact one.
    online = np.where(held[:, None], np.nan, exact.dev_world)
    solve = np.flatnonzero(held | (settled & ~np.isfinite(online).all(axis=1)))
    if len(solve):
        q_online, _ = solve_locked_equilibrium(
            controller, kinematics, q_star[solve], force_world[solve], sim_locked[solve], q_final[solve]
        )
        online[solve] = (
            kinematics.at_rest(q_online).p_world_tcp - kinematics.at_rest(q_star[solve]).p_world_tcp
        )
    # Linear, a priori: eq. 8/13/18 where nothing locks, the locked joints removed elsewhere.
    linear = apriori_linear.copy()
    rows = np.flatnonzero((apriori.locked != 0).any(axis=1))
    if len(rows):
        robot = kinematics.robot
        lock_at = np.where(apriori.locked[rows] > 0, robot.q_upper, robot.q_lower)
        linear[rows] = locked_deviation(
            controller, kinematics, q_star[rows], apriori.locked[rows], lock_at, force_world[rows]
        )
    norm_sim = np.linalg.norm(dev_sim, axis=1)
    columns = {
        "limit_active": store.flags(sim_locked != 0, valid=settled),
        "pred_limit_active": store.flags(apriori.locked != 0, valid=np.isfinite(apriori.q).all(axis=1)),
    }
    for suffix, dev in (("", apriori.dev_world), ("_online", online), ("_linear", linear)):
        columns[f"dev_pred_limits{suffix}"] = store.vectors(dev)
        columns[f"err_limits{suffix}"] = pa.array(np.linalg.norm(dev, axis=1) - norm_sim, pa.float64())
    return columns


TRACE_SCHEMA = pa.schema(
    [("episode_id", pa.int64()), ("t", pa.float32())]
    + [(f"dev_sim_{a}", pa.float32()) for a in AXES]
    + [(f"dev_pred_{a}", pa.float32()) for a in AXES]
    + [("err", pa.float32())]
)


def trace_table(
    controller: Controller,
    dynamics: PinocchioDynamics,
    ids: np.ndarray,
    force_world: np.ndarray,
    timeline: Timeline,
    trace_dev: np.ndarray,
    trace_q: np.ndarray,
    watch: Stopwatch,
) -> pa.Table:
    """Long table of the recorded samples: simulated and online-predicted deviations.

    The prediction at a sample is H(q(t)) f(t), with f(t) the force acting then (zero before
    the step and after the release); ``err`` is ‖ε̂(t)‖ - ‖ε_s(t)‖ [m]. The prediction's
    time goes to ``predict_traces_s`` of ``watch``.
    """
    n, n_samples = trace_dev.shape[:2]
    on = timeline.sample_force_on
    pred = np.zeros((n, n_samples, 3))
    q_on = trace_q[:, on].reshape(-1, trace_q.shape[2])
    f_on = np.repeat(force_world, on.sum(), axis=0)
    watch.lap("tables_s")
    pred[:, on] = predict_deviation(controller, dynamics, q_on, f_on).reshape(n, -1, 3)
    watch.lap("predict_traces_s")
    return trace_samples(ids, timeline, trace_dev, pred)


def trace_samples(ids: np.ndarray, timeline: Timeline, trace_dev: np.ndarray, pred: np.ndarray) -> pa.Table:
    """The traces table of episodes ``ids``: simulated and predicted deviations [m] (n,
    samples, 3) at the timeline's samples, and ``err`` = ‖ε̂(t)‖ − ‖ε_s(t)‖ [m]; NaN where
    the simulation recorded nothing."""
    n, n_samples = trace_dev.shape[:2]
    pred = np.where(np.isnan(trace_dev[:, :, :1]), np.nan, pred)
    err = np.linalg.norm(pred, axis=2) - np.linalg.norm(trace_dev, axis=2)
    columns = {
        "episode_id": np.repeat(ids, n_samples),
        "t": np.tile(timeline.sample_times, n).astype(np.float32),
    }
    for k, a in enumerate(AXES):
        columns[f"dev_sim_{a}"] = trace_dev[:, :, k].reshape(-1).astype(np.float32)
    for k, a in enumerate(AXES):
        columns[f"dev_pred_{a}"] = pred[:, :, k].reshape(-1).astype(np.float32)
    columns["err"] = err.reshape(-1).astype(np.float32)
    return pa.table(columns, schema=TRACE_SCHEMA)
