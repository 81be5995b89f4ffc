"""What a batch of episodes of a scene measured (:class:`ChainResults`), and several batches'
results put back in the episodes' order (:func:`merge_results`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from harness.simulation.lockstep import EpisodeResults


@dataclass(frozen=True)
class ChainResults:
    """What a batch of episodes of a scene measured, (n, ...) each; static values NaN where the
    episode failed.

    Attributes:
        episodes: the load point's deviation and the lockstep outcome; ``q_final``,
            ``q_before`` and ``trace_q`` hold every arm's joints, arm 1's first [rad],
            (n, nv_arms); ``rot_sim`` the load frame's rotation.
        p_tcp_before, p_tcp_final: each arm's tool point at the onset and at the static state
            [m], (n, r, 3).
        tau_before, tau_final: each arm's commanded joint torques there [N·m], (n, nv_i) each;
            NaN without an object (a single arm carries the whole load).
        weld_torque_before, weld_torque_final: the joint torques the weld's constraint force
            applies to each arm there (MuJoCo's ``qfrc_constraint`` of the last physics step,
            J_tcpᵀ of the wrench the object applies to the tool) [N·m], (n, nv_i) each: each
            arm's share of the load whatever its plant's friction or torque errors (with joint
            stops, a stop's force where one holds a joint is in it too); NaN without an object.
        weld_before, weld_final: each weld's position residual there, the distance between the
            arm's tool point and its end of the object [m], (n, r); (n, 0) without an object.
        weld_rotation_final: each weld's rotation residual at the static state [rad], (n, r).
    """

    episodes: EpisodeResults
    p_tcp_before: np.ndarray
    p_tcp_final: np.ndarray
    tau_before: tuple[np.ndarray, ...]
    tau_final: tuple[np.ndarray, ...]
    weld_torque_before: tuple[np.ndarray, ...]
    weld_torque_final: tuple[np.ndarray, ...]
    weld_before: np.ndarray
    weld_final: np.ndarray
    weld_rotation_final: np.ndarray


def merge_results(parts: Sequence[tuple[np.ndarray, ChainResults]], n: int) -> ChainResults:
    """The results of several batches of one scene, in the episodes' order.

    Args:
        parts: each batch's episodes (their indices among the n) and its results.
        n: the episodes in all.
    """

    def gather(values: list[np.ndarray]) -> np.ndarray:
        out = np.empty((n, *values[0].shape[1:]), dtype=values[0].dtype)
        for (rows, _), value in zip(parts, values, strict=True):
            out[rows] = value
        return out

    episodes = EpisodeResults(
        **{
            f.name: gather([getattr(p.episodes, f.name) for _, p in parts])
            for f in dataclasses.fields(EpisodeResults)
        }
    )
    rest: dict[str, Any] = {}
    for f in dataclasses.fields(ChainResults):
        if f.name == "episodes":
            continue
        first = getattr(parts[0][1], f.name)
        if isinstance(first, tuple):
            rest[f.name] = tuple(gather([getattr(p, f.name)[a] for _, p in parts]) for a in range(len(first)))
        else:
            rest[f.name] = gather([getattr(p, f.name) for _, p in parts])
    return ChainResults(episodes=episodes, **rest)
