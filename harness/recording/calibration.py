"""The plant's friction fitted to a recording through its simulation twin.

The recording's ``ok`` steps are replayed (:mod:`harness.recording.twin`) under a base plant
whose Coulomb torques are scaled by s, and s is chosen to minimise the squared distance between
the twin's and the measured deviations, Σ_k ‖ε_twin,k(s) − ε_k‖². Dry friction with stiction
is the imperfection that biases the static deviation below the prediction (the README's
plant section): the twin explains with it what the ideal model overestimates.

- **The scale**, a 1-D least-squares fit: Gauss-Newton steps in s from 0 and ``max_scale``/4,
  the twin's derivative the secant of the last two evaluations (the deviations are nearly
  linear in the friction, so a few steps reach 0.2 % of ``max_scale``, the default
  resolution); should they not converge, a coarse grid over [0, ``max_scale``] brackets the
  minimum and a bounded Brent search refines it.
  Every evaluation is one lockstep batch of all steps.
- **Its confidence interval** (95 %): the twin linearised at ŝ (the deviations' derivative in
  s, the last secant), and the fit bootstrapped over the steps
  (a step's three components resampled together), percentiles 2.5 and 97.5, clipped at 0.
- **Per-joint Coulomb torques**, when the data can tell them apart: Gauss-Newton steps from
  ŝ times the base torques (the Jacobian by forward differences, one evaluation per joint);
  they are reported when the fit is better and every joint's standard error, from the
  residual variance and (GᵀG)⁻¹, is within a quarter of its value; otherwise null.
- **The residual**: the root mean square over the steps of ‖ε_twin(ŝ) − ε‖ [m].
- **The overestimation explained**: of the paper's prediction's overestimation over the steps,
  Σ (‖ε̂‖ − ‖ε‖) (ε̂ online: H at the plateau's configuration), the part the fitted twin
  accounts for, Σ (‖ε̂‖ − ‖ε_twin(ŝ)‖), as a fraction; null when the mean overestimation is
  within two standard errors of zero (nothing but noise to explain).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar

from harness.campaign.shard import prediction_dynamics
from harness.errors import RecordingError
from harness.prediction.linear import predict_deviation
from harness.recording.kind import RecordingPlan, prediction_scenario, replay
from harness.recording.measurement import OK
from harness.scenario.plant import Plant
from harness.simulation.friction import GAZ2019_COULOMB_NM

SECANT_STEPS = 8  # Gauss-Newton steps at most before the grid and Brent take over
GRID = (0.0, 0.125, 0.25, 0.5, 1.0)  # fractions of max_scale: the fallback's coarse bracket
BOOTSTRAP = 2000
IDENTIFIABLE_SE = 0.25  # a per-joint torque is told when its standard error is within this of it
GAUSS_NEWTON_STEPS = 2


@dataclass(frozen=True)
class Calibration:
    """The fitted friction (the ``calibrate-plant --json`` keys, and more).

    Attributes:
        friction_scale: ŝ, the factor on the base plant's Coulomb torques.
        friction_scale_ci: its 95 % confidence interval.
        coulomb_nm: the per-joint Coulomb torques fitted [N·m], or None when not identifiable.
        coulomb_nm_se: their standard errors [N·m], or None.
        residual_m: rms of ‖ε_twin(ŝ) − ε‖ over the steps [m].
        residual_ideal_m: the same for the ideal plant (s = 0) [m].
        overestimation_m: mean of ‖ε̂‖ − ‖ε‖ over the steps [m].
        overestimation_explained: the fraction of it the fitted twin explains, or None.
        plant: the fitted ``[plant]`` section (the base plant with friction_scale = ŝ).
        steps: the steps fitted.
        evaluations: twin batches simulated (the per-joint fit's included).
        scale_trace: (s, sum of squares [m²]) of every evaluation.
    """

    friction_scale: float
    friction_scale_ci: tuple[float, float]
    coulomb_nm: list[float] | None
    coulomb_nm_se: list[float] | None
    residual_m: float
    residual_ideal_m: float
    overestimation_m: float
    overestimation_explained: float | None
    plant: dict[str, Any]
    steps: int
    evaluations: int
    scale_trace: list[tuple[float, float]]

    def as_json(self) -> dict[str, Any]:
        """The JSON object of ``calibrate-plant --json`` (the contract's keys first)."""
        out = {
            "friction_scale": self.friction_scale,
            "friction_scale_ci": list(self.friction_scale_ci),
            "coulomb_nm": self.coulomb_nm,
            "residual_m": self.residual_m,
            "overestimation_explained": self.overestimation_explained,
            "plant": self.plant,
        }
        out.update(
            coulomb_nm_se=self.coulomb_nm_se,
            residual_ideal_m=self.residual_ideal_m,
            overestimation_m=self.overestimation_m,
            steps=self.steps,
            evaluations=self.evaluations,
        )
        return out


def base_plant(plant: Plant, robot_name: str, nv: int, where: str) -> Plant:
    """The plant whose Coulomb torques the calibration scales: ``plant`` when it has Coulomb
    friction, else the ideal plant with the Panda's published torques (Gaz et al. 2019).

    Raises:
        RecordingError: no Coulomb torques, on a robot other than the Panda.
    """
    if plant.friction == "coulomb" and np.any(plant.joint("coulomb_nm", nv)):
        return plant
    if robot_name != "panda":
        raise RecordingError(
            f'{where}: the calibration scales a [plant] with friction = "coulomb" and coulomb_nm; '
            f"give one (--plant) for the {robot_name}"
        )
    return dataclasses.replace(plant, friction="coulomb", coulomb_nm=GAZ2019_COULOMB_NM, friction_scale=1.0)


def calibrate(
    recording: RecordingPlan,
    base: Plant,
    *,
    max_scale: float = 4.0,
    per_joint: bool = True,
    scale_tol: float = 2e-3,
    seed: int = 0,
    log: Callable[[str], None] = lambda message: None,
) -> Calibration:
    """Fit the friction of ``base`` to the recording's ``ok`` steps (see the module's docstring).

    Args:
        recording: the recording, its steps measured.
        base: the plant whose Coulomb torques are scaled.
        max_scale: the largest scale searched.
        per_joint: also fit per-joint Coulomb torques.
        scale_tol: the search's resolution, a fraction of ``max_scale``.
        seed: the bootstrap's.
        log: called with a line per twin batch.

    Raises:
        RecordingError: the recording has no ``ok`` step.
    """
    m = recording.measured
    rows = np.flatnonzero((m.status == OK) & np.isfinite(m.dev).all(axis=1))
    if not len(rows):
        raise RecordingError(f"{recording.spec.path}: no ok step to calibrate on")
    measured = m.dev[rows]
    nv = recording.robot.nv
    trace: list[tuple[float, float]] = []
    cache: dict[float, np.ndarray] = {}
    batches = [0]

    def twin(plant: Plant) -> np.ndarray:
        batches[0] += 1
        dev = replay(recording, plant, rows).dev
        return np.where(np.isfinite(dev), dev, 0.0)

    def at_scale(s: float) -> np.ndarray:
        s = round(float(s), 12)
        if s not in cache:
            cache[s] = twin(dataclasses.replace(base, friction_scale=s))
            trace.append((s, float(((cache[s] - measured) ** 2).sum())))
            log(f"friction_scale {s:.4f}: rms ‖ε_twin − ε‖ {np.sqrt(trace[-1][1] / len(rows)) * 1e6:.3f} µm")
        return cache[s]

    def cost(s: float) -> float:
        return float(((at_scale(s) - measured) ** 2).sum())

    scale, slope = _search(at_scale, cost, lambda: list(cache), measured, max_scale, scale_tol)
    residual = at_scale(scale) - measured
    ci = _bootstrap_ci(scale, residual, slope, seed)
    coulomb = coulomb_se = None
    if per_joint:
        coulomb, coulomb_se = _per_joint(base, scale, nv, twin, measured, float((residual**2).sum()))
    # The paper's prediction online, against the measured and the fitted twin's deviations.
    scenario = prediction_scenario(recording.spec, len(m))
    predicted = predict_deviation(
        recording.spec.controller.build(), prediction_dynamics(scenario), m.q_plateau[rows], m.force[rows]
    )
    norm_pred = np.linalg.norm(predicted, axis=1)
    over = norm_pred - np.linalg.norm(measured, axis=1)
    explained_part = norm_pred - np.linalg.norm(at_scale(scale), axis=1)
    # Nothing to explain when the mean overestimation is within two standard errors of zero
    # (the measurement's noise, the force sensor's included, is then all there is).
    spread = float(over.std(ddof=1) / np.sqrt(len(over))) if len(over) > 1 else float("inf")
    explained = float(explained_part.sum() / over.sum()) if abs(over.mean()) > 2.0 * spread else None
    plant = dataclasses.replace(base, friction_scale=scale)
    return Calibration(
        friction_scale=scale,
        friction_scale_ci=ci,
        coulomb_nm=coulomb,
        coulomb_nm_se=coulomb_se,
        residual_m=float(np.sqrt(np.mean(np.sum(residual**2, axis=1)))),
        residual_ideal_m=float(np.sqrt(np.mean(np.sum((at_scale(0.0) - measured) ** 2, axis=1)))),
        overestimation_m=float(over.mean()),
        overestimation_explained=explained,
        plant=plant.resolved(),
        steps=len(rows),
        evaluations=batches[0],
        scale_trace=sorted(trace),
    )


def _search(
    at_scale: Callable[[float], np.ndarray],
    cost: Callable[[float], float],
    evaluated: Callable[[], list[float]],
    measured: np.ndarray,
    max_scale: float,
    scale_tol: float,
) -> tuple[float, np.ndarray]:
    """ŝ, and d ε_twin / d s there [m] (k, 3): Gauss-Newton in s with the secant of the last
    two evaluations as the twin's derivative, from 0 and a quarter of ``max_scale`` (the
    deviations are nearly linear in the friction: a few steps), ŝ the best scale evaluated;
    a grid and a bounded Brent search instead when that does not converge."""
    a, b = 0.0, 0.25 * max_scale
    for _ in range(SECANT_STEPS):
        slope = (at_scale(b) - at_scale(a)) / (b - a)
        gg = float(np.sum(slope * slope))
        if gg == 0.0:
            break
        step = -float(np.sum(slope * (at_scale(b) - measured))) / gg
        new = float(np.clip(b + step, 0.0, max_scale))
        if abs(new - b) <= scale_tol * max_scale:
            cost(new)
            return min(evaluated(), key=cost), slope
        a, b = b, new
    grid = [g * max_scale for g in GRID]
    costs = [cost(s) for s in grid]
    best = int(np.argmin(costs))
    lo, hi = grid[max(0, best - 1)], grid[min(len(grid) - 1, best + 1)]
    found = minimize_scalar(cost, bounds=(lo, hi), method="bounded", options={"xatol": scale_tol * max_scale})
    scale = float(found.x) if found.fun <= costs[best] else grid[best]
    return scale, _slope(at_scale, scale, max_scale)


def _slope(at_scale: Callable[[float], np.ndarray], scale: float, max_scale: float) -> np.ndarray:
    """d ε_twin / d s at ``scale`` [m], (k, 3), by a central difference (forward at 0)."""
    h = 0.05 * max(scale, 0.05 * max_scale)
    lo = max(0.0, scale - h)
    return (at_scale(scale + h) - at_scale(lo)) / (scale + h - lo)


def _bootstrap_ci(scale: float, residual: np.ndarray, slope: np.ndarray, seed: int) -> tuple[float, float]:
    """The 95 % interval of ŝ from the fit linearised at ŝ, bootstrapped over the steps."""
    rng = np.random.default_rng(seed)
    k = len(residual)
    gr = np.einsum("ka,ka->k", slope, residual)
    gg = np.einsum("ka,ka->k", slope, slope)
    picks = rng.integers(0, k, size=(BOOTSTRAP, k))
    with np.errstate(invalid="ignore", divide="ignore"):
        shifted = scale - gr[picks].sum(axis=1) / gg[picks].sum(axis=1)
    shifted = shifted[np.isfinite(shifted)]
    if not len(shifted):
        return scale, scale
    lo, hi = np.percentile(shifted, [2.5, 97.5])
    return max(0.0, float(lo)), max(0.0, float(hi))


def _per_joint(
    base: Plant,
    scale: float,
    nv: int,
    twin: Callable[[Plant], np.ndarray],
    measured: np.ndarray,
    scalar_cost: float,
) -> tuple[list[float] | None, list[float] | None]:
    """Per-joint Coulomb torques by Gauss-Newton from the scalar fit, or (None, None) when the
    data cannot tell them apart (see the module's docstring)."""
    c = base.coulomb_torque(nv) * scale
    if not c.any():
        return None, None
    step_size = np.maximum(0.1 * c, 0.02 * c.max())

    def deviations(torques: np.ndarray) -> np.ndarray:
        plant = dataclasses.replace(base, coulomb_nm=tuple(float(v) for v in torques), friction_scale=1.0)
        return twin(plant)

    dev = deviations(c)
    cost = float(((dev - measured) ** 2).sum())
    G = np.zeros((measured.size, nv))
    for _ in range(GAUSS_NEWTON_STEPS):
        for j in range(nv):
            bumped = c.copy()
            bumped[j] += step_size[j]
            G[:, j] = ((deviations(bumped) - dev) / step_size[j]).reshape(-1)
        normal = G.T @ G
        rhs = -G.T @ (dev - measured).reshape(-1)
        damping = 1e-6 * np.trace(normal) / nv
        proposal = np.maximum(0.0, c + np.linalg.solve(normal + damping * np.eye(nv), rhs))
        trial = deviations(proposal)
        trial_cost = float(((trial - measured) ** 2).sum())
        if trial_cost >= cost:
            break
        c, dev, cost = proposal, trial, trial_cost
    dof = max(1, measured.size - nv)
    sigma2 = cost / dof
    normal = G.T @ G
    eigenvalues, vectors = np.linalg.eigh(normal)
    if eigenvalues.min() <= 1e-12 * max(eigenvalues.max(), 1e-300):
        return None, None
    covariance = (vectors / eigenvalues) @ vectors.T * sigma2
    se = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    if cost > scalar_cost or np.any(se > IDENTIFIABLE_SE * np.maximum(c, 1e-12)):
        return None, None
    return [float(v) for v in c], [float(v) for v in se]
