"""An axis-aligned box of loads, deviations or tolerances: what a polytope is the image of
(:mod:`harness.prediction.polytopes`), and a scenario's force box."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Box:
    """An axis-aligned box ``lo ≤ x ≤ hi`` of loads or deviations (same unit as the values).

    Vertex ``v`` of :meth:`vertices` has coordinate ``k`` at ``hi[k]`` when bit ``k`` of ``v``
    is set, else at ``lo[k]``: for m = 3, vertex 0 is (lo, lo, lo), 1 is (hi, lo, lo), 2 is
    (lo, hi, lo), ..., 7 is (hi, hi, hi).

    Attributes:
        lo: lower corner, (m,).
        hi: upper corner, (m,).

    Raises:
        ValueError: the corners have other shapes, are not finite, or ``lo < hi`` fails.
    """

    lo: np.ndarray
    hi: np.ndarray

    def __post_init__(self) -> None:
        lo = np.array(self.lo, dtype=float).reshape(-1)
        hi = np.array(self.hi, dtype=float).reshape(-1)
        if lo.shape != hi.shape or lo.size == 0:
            raise ValueError(f"box corners of different sizes: {lo.size} and {hi.size}")
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise ValueError("box corners must be finite")
        if not (lo < hi).all():
            raise ValueError(f"a box needs lo < hi on every axis, got lo {lo.tolist()}, hi {hi.tolist()}")
        lo.setflags(write=False)
        hi.setflags(write=False)
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    @classmethod
    def symmetric(cls, half_widths: np.ndarray | list[float] | tuple[float, ...]) -> Box:
        """The box ``-w ≤ x ≤ w`` for half-widths ``w > 0``."""
        w = np.asarray(half_widths, dtype=float)
        return cls(-w, w)

    @property
    def dim(self) -> int:
        """Its dimension m."""
        return len(self.lo)

    @property
    def center(self) -> np.ndarray:
        """(lo + hi) / 2, (m,)."""
        return (self.lo + self.hi) / 2.0

    @property
    def half_widths(self) -> np.ndarray:
        """(hi - lo) / 2, (m,)."""
        return (self.hi - self.lo) / 2.0

    def vertices(self) -> np.ndarray:
        """The 2^m vertices in the order of the class docstring, (2^m, m)."""
        bits = (np.arange(2**self.dim)[:, None] >> np.arange(self.dim)) & 1
        return np.where(bits == 1, self.hi, self.lo)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` points uniform in the box, (n, m)."""
        return rng.uniform(self.lo, self.hi, size=(n, self.dim))
