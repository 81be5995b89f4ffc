"""Where the time of a loop goes: seconds accumulated per named part, for the profiles.

A :class:`Stopwatch` runs from its creation; each :meth:`~Stopwatch.lap` gives the time since
the previous lap to the part it names, so that the parts of a loop add up to its whole time.
A lap costs about a tenth of a microsecond, nothing next to a step of a batch.
"""

from __future__ import annotations

import time


class Stopwatch:
    """Seconds per named part [s], accumulated over laps."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._last = time.perf_counter()

    def lap(self, part: str) -> None:
        """Give the time since the previous lap (or the start) to ``part``."""
        now = time.perf_counter()
        self.seconds[part] = self.seconds.get(part, 0.0) + now - self._last
        self._last = now

    def restart(self) -> None:
        """Forget the time since the previous lap (time spent outside what is profiled)."""
        self._last = time.perf_counter()
