"""The lockstep loop's per-step bookkeeping, compiled: one call per part of a step, one loop
over the episodes still running, instead of a dozen NumPy passes over the whole batch.

They copy values and compare them, and compute nothing else, so the loop records exactly what
its NumPy form did. What runs only now and then (the force onset, the fixed step, the settle
checks) stays in NumPy, in :mod:`harness.simulation.lockstep`.

Every kernel takes ``active``, the indices of the episodes still running in its first
``n_active`` entries, in increasing order; a kernel that ends episodes compacts it in place
and returns the new count.
"""

from __future__ import annotations

import numpy as np

from harness.numerics.small_linalg import jit

# Phases of an episode, and the statuses the loop sets (harness.simulation.lockstep's).
HOLD, FORCE, RELEASE, DONE = 0, 1, 2, 3
OK, JOINT_LIMIT, UNSTABLE, QP_FAILED = 0, 2, 3, 5


@jit
def record(
    step, active, n_active, phase, delay, record_every, force_off, point, q_record, trace_p, trace_q,
    recent_p, recent_q,
):  # fmt: skip
    """Record this step's trace samples and the settle window's ring slot.

    An episode's sample falls on this step when its own clock (the step less its delay) is
    a multiple of ``record_every``, unless it is in a force phase beyond the shortest one;
    the ring (``recent_p``, and ``recent_q`` when it has slots) holds the watched point and the
    configuration at every step of the settle window.
    """
    window = recent_p.shape[1]
    slot = step % window
    keep_q = recent_q.shape[1] > 0
    for a in range(n_active):
        i = active[a]
        nominal = step - delay[i]
        if nominal % record_every == 0 and (phase[i] != FORCE or step < force_off):
            k = nominal // record_every
            for c in range(point.shape[1]):
                trace_p[i, k, c] = point[i, c]
            for c in range(q_record.shape[1]):
                trace_q[i, k, c] = q_record[i, c]
        for c in range(point.shape[1]):
            recent_p[i, slot, c] = point[i, c]
        if keep_q:
            for c in range(q_record.shape[1]):
                recent_q[i, slot, c] = q_record[i, c]


@jit
def end_phases(step, active, n_active, phase, released, release_steps, force_active):
    """The force of the episodes out of their force phase to zero (it still acts on the step
    of their release), the episodes whose release phase is over done; the new count."""
    m = 0
    for a in range(n_active):
        i = active[a]
        if phase[i] != FORCE and released[i] != step + 1:
            for c in range(force_active.shape[1]):
                force_active[i, c] = 0.0
        if phase[i] == RELEASE and step - released[i] >= release_steps:
            phase[i] = DONE
        else:
            active[m] = i
            m += 1
    return m


@jit
def end_failed(
    step, active, n_active, failed, warnings, divergence_warnings, qpos, qvel, q_lower, q_upper,
    max_joint_speed, stops, controller_failed, status, phase, delay, record_every, trace_p, trace_q,
):  # fmt: skip
    """End the episodes that failed in this step; the new count.

    An episode diverged when its step failed, MuJoCo counted a divergence warning, its state
    is not finite or a joint is faster than ``max_joint_speed``; it left its range when a
    coordinate is outside ``[q_lower, q_upper]`` (unless ``stops``); its controller failed
    when ``controller_failed``. An episode still ``ok`` that did any of these gets the status
    of the first in that order, is done, and its trace ends at this step.
    """
    m = 0
    for a in range(n_active):
        i = active[a]
        diverged = failed[i]
        for w in divergence_warnings:
            if warnings[i, w, 1] > 0:
                diverged = True
        fastest = 0.0
        for j in range(qvel.shape[1]):
            v = qvel[i, j]
            if not np.isfinite(v):
                diverged = True
            elif abs(v) > fastest:
                fastest = abs(v)
        if fastest > max_joint_speed:
            diverged = True
        out_of_range = False
        for j in range(qpos.shape[1]):
            q = qpos[i, j]
            if not np.isfinite(q):
                diverged = True
            if q < q_lower[j] or q > q_upper[j]:
                out_of_range = True
        out_of_range = out_of_range and not stops
        if status[i] == OK and (diverged or out_of_range or controller_failed[i]):
            if diverged:
                status[i] = UNSTABLE
            elif controller_failed[i]:
                status[i] = QP_FAILED
            else:
                status[i] = JOINT_LIMIT
            phase[i] = DONE
            first_lost = (step - delay[i]) // record_every + 1
            trace_p[i, first_lost:] = np.nan
            trace_q[i, first_lost:] = np.nan
        else:
            active[m] = i
            m += 1
    return m
