"""Every prediction of a batch of simulated episodes of a scene, and the simulation's own figures
to compare them with: what a shard of an N-arm campaign computes after its lockstep batch.

:func:`predict_chain_episodes` takes the simulation's :class:`~harness.simulation.chain_driver.ChainResults`
and each arm's compliance, and gives, per episode:

- the hook's deviation predicted online by the 6-D adjoint law (exact secant lever arms, and
  the first-order variant), a priori at q*, and by eq. 22 online and a priori (the paper's,
  positions only, compared with the tool points' mean displacement);
- each arm's share of the load, predicted (online and a priori) and simulated (from its joint
  torques, as a real robot measures it, and from the weld's own force, which holds under
  friction too);
- a bound on what the welds' give moves the hook: the change of the largest position residual
  plus the largest rotation residual times the lever from the hook to the farthest weld.

:func:`compensate` sets the gains that make up one arm's loss (eq. 23–24 for r arms, the
paper's and the adjoint form, split as :func:`~harness.prediction.chain_laws.split_weights`
says), and :func:`chain_max_pole_real` judges the closed chain's stability at q*, for the
Cartesian computed torque.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.base import critical_damping_full
from harness.prediction.chain import (
    ChainPredictor,
    ChainState,
    PoseCompliance,
    PositionCompliance,
    gravity_torques,
    tool_wrench_from_torques,
    tool_wrench_from_weld,
)
from harness.prediction.chain_laws import (
    closed_loop_poles,
    compensation_adjoint,
    compensation_paper,
    point_adjoint,
    split_weights,
)
from harness.simulation.chain_results import ChainResults

FORMS = ("paper", "adjoint")


@dataclass(frozen=True)
class ChainPredictions:
    """The predictions of a batch of episodes and the simulation's figures they predict, (n, ...)
    each; NaN where the episode did not settle (online figures) or was not simulated.

    Attributes:
        dev_pred_6d: the hook's deviation, online 6-D adjoint law [m], (n, 3).
        rot_pred_6d: the object's rotation it predicts [rad], (n, 3).
        dev_pred_6d_first_order: the same with the first-order adjoint [m], (n, 3).
        dev_pred_6d_apriori: the 6-D law at q* [m], (n, 3).
        dev_pred_6d_tcp_mean: the tool points' mean displacement the 6-D law predicts [m], (n, 3).
        dev_pred_eq22: eq. 22 online [m], (n, 3).
        dev_pred_eq22_apriori: eq. 22 at q* [m], (n, 3).
        dev_sim_tcp: each tool point's simulated displacement [m], (r, n, 3).
        dev_sim_tcp_mean: their mean [m], (n, 3).
        load_share_pred: each arm's predicted share of the load, the force its tool receives
            [N], (r, n, 3).
        load_share_pred_apriori: the same at q*, at the hook [N], (r, n, 3).
        load_share_sim: each arm's share estimated from its joint torques [N], (r, n, 3).
        load_share_weld: each arm's share from the weld's force on it [N], (r, n, 3).
        weld_hook_shift: the bound on what the welds' give moves the hook [m], (n,).
    """

    dev_pred_6d: np.ndarray
    rot_pred_6d: np.ndarray
    dev_pred_6d_first_order: np.ndarray
    dev_pred_6d_apriori: np.ndarray
    dev_pred_6d_tcp_mean: np.ndarray
    dev_pred_eq22: np.ndarray
    dev_pred_eq22_apriori: np.ndarray
    dev_sim_tcp: np.ndarray
    dev_sim_tcp_mean: np.ndarray
    load_share_pred: np.ndarray
    load_share_pred_apriori: np.ndarray
    load_share_sim: np.ndarray
    load_share_weld: np.ndarray
    weld_hook_shift: np.ndarray


def predict_chain_episodes(
    predictor: ChainPredictor,
    results: ChainResults,
    q_star: np.ndarray,
    load: np.ndarray,
    compliance6: PoseCompliance,
    compliance3: PositionCompliance,
) -> ChainPredictions:
    """Every prediction of a batch of episodes (see the module's docstring).

    Args:
        predictor: the scene's predictor.
        results: the simulated batch.
        q_star: the commanded configurations [rad], (n, nv_arms).
        load: the load at the hook, (force [N]; torque [N·m]) world axes, (n, 6).
        compliance6: each arm's 6-D compliance at the episodes' rows.
        compliance3: each arm's 3 × 3 position compliance likewise.
    """
    scene = predictor.scene
    n, r = len(q_star), scene.n_arms
    e = results.episodes
    rows = np.arange(n)
    star = predictor.state(q_star)
    apriori, shares_apriori = predictor.apriori(compliance6, rows, star, load)
    eq22_apriori = predictor.eq22(compliance3, rows, star, load[:, :3])
    nan3, nanr = np.full((n, 3), np.nan), np.full((r, n, 3), np.nan)
    online, rot, first_order, eq22, tcp_mean_6d = (nan3.copy() for _ in range(5))
    share_pred, share_sim, share_weld = nanr.copy(), nanr.copy(), nanr.copy()
    settled = np.isfinite(e.q_final).all(axis=1) & np.isfinite(e.q_before).all(axis=1)
    if settled.any():
        s = np.flatnonzero(settled)
        before, final, star_s = predictor.state(e.q_before[s]), predictor.state(e.q_final[s]), star.rows(s)
        exact = predictor.online(compliance6, s, star_s, before, final, load[s])
        online[s], rot[s] = exact.hook[:, :3], exact.hook[:, 3:]
        tcp_mean_6d[s] = exact.tools.mean(axis=0)
        first_order[s] = predictor.online(compliance6, s, star_s, before, final, load[s], secant=False).hook[
            :, :3
        ]
        eq22[s] = predictor.eq22_online(compliance3, s, before, final, load[s])
        share_pred[:, s] = exact.tool_wrench[:, :, :3]
        if scene.has_object:
            for arm, (dynamics, q_before, q_final) in enumerate(
                zip(predictor.dynamics, scene.split(e.q_before[s]), scene.split(e.q_final[s]), strict=True)
            ):
                w_final = tool_wrench_from_torques(
                    final.J[arm], results.tau_final[arm][s], gravity_torques(dynamics, q_final)
                )
                w_before = tool_wrench_from_torques(
                    before.J[arm], results.tau_before[arm][s], gravity_torques(dynamics, q_before)
                )
                share_sim[arm, s] = (w_final - w_before)[:, :3]
                weld_final = tool_wrench_from_weld(final.J[arm], results.weld_torque_final[arm][s])
                weld_before = tool_wrench_from_weld(before.J[arm], results.weld_torque_before[arm][s])
                share_weld[arm, s] = (weld_final - weld_before)[:, :3]
        else:
            share_sim[0, s] = share_weld[0, s] = load[s, :3]
    tcp_dev = np.transpose(results.p_tcp_final - results.p_tcp_before, (1, 0, 2)).copy()
    tcp_dev[:, ~settled] = np.nan
    if scene.has_object:
        lever = np.linalg.norm(star.r_hook_tcp, axis=2).max(axis=0)
        shift = (
            np.abs(results.weld_final - results.weld_before).max(axis=1)
            + results.weld_rotation_final.max(axis=1) * lever
        )
    else:
        shift = np.zeros(n)
    return ChainPredictions(
        dev_pred_6d=online,
        rot_pred_6d=rot,
        dev_pred_6d_first_order=first_order,
        dev_pred_6d_apriori=apriori[:, :3],
        dev_pred_6d_tcp_mean=tcp_mean_6d,
        dev_pred_eq22=eq22,
        dev_pred_eq22_apriori=eq22_apriori,
        dev_sim_tcp=tcp_dev,
        dev_sim_tcp_mean=tcp_dev.mean(axis=0),
        load_share_pred=share_pred,
        load_share_pred_apriori=shares_apriori[:, :, :3],
        load_share_sim=share_sim,
        load_share_weld=share_weld,
        weld_hook_shift=shift,
    )


def compensate(
    K: np.ndarray,
    rows: np.ndarray,
    state: ChainState,
    losing: int,
    delta: float,
    form: str,
    split: str = "stiffness",
) -> None:
    """Make up arm ``losing``'s change of gain on the others, in place (eq. 23–24 for r arms).

    Args:
        K: every arm's K_Px of every episode [1/s²], (r, n, 6, 6); arm ``losing``'s of ``rows``
            is already the changed gain.
        rows: the episodes compensated, (k,).
        state: the chain where the compensation is evaluated (at q*, or where the arms carry
            the load), one row per episode of ``rows``.
        losing: the arm whose gains changed.
        delta: its change, ΔK = delta × I [1/s²] (negative: it softens).
        form: ``"paper"`` (the position blocks at the tool points) or ``"adjoint"`` (the 6-D
            stiffnesses at the hook).
        split: how the others share the loss (:func:`~harness.prediction.chain_laws.split_weights`),
            each arm's stiffness in that form taken with its gains before the change.
    """
    if form not in FORMS:
        raise ValueError(f"unknown compensation form {form!r}; allowed: {', '.join(FORMS)}")
    gains = K[:, rows].copy()
    gains[losing] -= delta * np.eye(6)  # the stiffness the split is measured by: before the loss
    if form == "paper":
        L = state.position_apparent_mass()
        S = np.matmul(L, gains[:, :, :3, :3])
        alpha = split_weights(S, losing, split)
        change = compensation_paper(L, losing, delta * np.eye(3), alpha)
        K[:, rows, :3, :3] += change
        return
    L = state.apparent_mass()
    Ad = point_adjoint(state.r_hook_tcp)
    S = np.matmul(Ad.transpose(0, 1, 3, 2), np.matmul(L, np.matmul(gains, Ad)))
    alpha = split_weights(S, losing, split)
    K[:, rows] += compensation_adjoint(L, state.r_hook_tcp, losing, delta * np.eye(6), alpha)


def chain_max_pole_real(predictor: ChainPredictor, star: ChainState, K: np.ndarray) -> np.ndarray:
    """The largest real part of the closed chain's poles at q* [1/s], (n,), for the Cartesian
    computed torque with every arm's K_Px (r, n, 6, 6) and its critical damping 2 K_Px^½."""
    r = len(K)
    D = critical_damping_full(K.reshape(-1, 6, 6)).reshape(K.shape)
    poles = closed_loop_poles(
        star.apparent_mass(),
        [(K[i], D[i]) for i in range(r)],
        star.r_hook_tcp,
        predictor.inertia_at_hook(star),
    )
    return poles.real.max(axis=1)
