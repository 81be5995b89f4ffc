"""Force steps found in the wrench, with hysteresis and a minimum duration.

The force's resting level is the median of the sensor-frame force over the whole recording
(a step recording rests most of the time); its departure r(t) = ‖f(t) − f_rest‖ [N]. A step
starts when r rises above ``on_n`` and ends when it falls back below ``off_n`` (hysteresis:
noise near one threshold cannot split a step); departures shorter than ``min_step_s`` are
bumps, not steps. Its onset is moved back to where r last rose above ``off_n``: the force had
begun then.

Each step gets three windows, each kept ``margin_s`` from the transitions:

- the **rest** window, ``rest_s`` long, ending ``margin_s`` before the onset: the reference
  of the deviation and the sensor's bias;
- the **plateau**, ``plateau_s`` long, ending ``margin_s`` before the release: where the
  static deviation and the force are read;
- the **release** window, ``rest_s`` long, starting ``margin_s`` after the release (what the
  robot came back to), cut at the next step's rest.

A step whose rest window would overlap the previous step (or start before the recording), or
whose plateau would start before the onset plus ``margin_s``, is ``too_short``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.errors import RecordingError
from harness.recording.config import Segmentation

# The dataset of the signals around every step found, for the report (results/README.md).
SEGMENTATION = "segmentation.parquet"


@dataclass(frozen=True)
class Step:
    """One force step, as sample index ranges ``[start, stop)`` on the joint states' clock.

    Attributes:
        onset: first sample of the step [index]; ``t_onset`` its time [s].
        release: first sample after it [index]; ``t_release`` its time [s].
        rest, plateau, after: the windows (start, stop) [indices].
        too_short: its windows do not fit (see the module's docstring).
    """

    onset: int
    release: int
    t_onset: float
    t_release: float
    rest: tuple[int, int]
    plateau: tuple[int, int]
    after: tuple[int, int]
    too_short: bool


def departure(force: np.ndarray) -> np.ndarray:
    """r(t) = ‖f(t) − median f‖ [N], (k,), for forces [N] (k, 3)."""
    return np.linalg.norm(force - np.median(force, axis=0), axis=1)


def find_steps(t: np.ndarray, force: np.ndarray, settings: Segmentation, source: str) -> list[Step]:
    """The force steps of a recording.

    Args:
        t: sample times [s], (k,), increasing.
        force: the sensor-frame force [N], (k, 3).
        settings: thresholds and windows.
        source: the wrench's file or topic, for the message.

    Raises:
        RecordingError: no step found.
    """
    r = departure(force)
    on, off = settings.on_n, settings.off_n
    segments: list[tuple[int, int]] = []
    inside, start = False, 0
    for i in np.flatnonzero((r > on) | (r < off)):  # only the samples that can switch the state
        if not inside and r[i] > on:
            inside, start = True, int(i)
        elif inside and r[i] < off:
            inside = False
            segments.append((start, int(i)))
    # A departure still going on at the end has no release: it is no step.
    steps: list[Step] = []
    previous_release = None
    for start, stop in segments:
        if t[stop] - t[start] < settings.min_step_s:
            continue
        onset = start
        while (
            onset > 0 and r[onset - 1] >= off and (previous_release is None or onset - 1 >= previous_release)
        ):
            onset -= 1
        steps.append(_windows(t, onset, stop, previous_release, settings))
        previous_release = stop
    steps = [
        _cut_after(s, steps[k + 1].rest[0] if k + 1 < len(steps) else len(t)) for k, s in enumerate(steps)
    ]
    if not steps:
        raise RecordingError(
            f"{source}: no force step found: the force never left its resting level by more than "
            f"{on:g} N (segmentation.on_n) for {settings.min_step_s:g} s (segmentation.min_step_s); "
            f"largest departure {r.max():.3g} N"
        )
    return steps


def _windows(t: np.ndarray, onset: int, release: int, previous: int | None, s: Segmentation) -> Step:
    def index(time: float) -> int:
        return int(np.searchsorted(t, time))

    rest = (index(t[onset] - s.margin_s - s.rest_s), index(t[onset] - s.margin_s))
    plateau = (index(t[release] - s.margin_s - s.plateau_s), index(t[release] - s.margin_s))
    after = (index(t[release] + s.margin_s), index(t[release] + s.margin_s + s.rest_s))
    too_short = (
        t[onset] - s.margin_s - s.rest_s < t[0]
        or (previous is not None and rest[0] < previous)
        or t[plateau[0]] < t[onset] + s.margin_s
        or rest[1] - rest[0] < 2
        or plateau[1] - plateau[0] < 2
    )
    return Step(onset, release, float(t[onset]), float(t[release]), rest, plateau, after, too_short)


def _cut_after(step: Step, limit: int) -> Step:
    after = (min(step.after[0], limit), min(step.after[1], limit))
    return Step(
        step.onset, step.release, step.t_onset, step.t_release, step.rest, step.plateau, after, step.too_short
    )
