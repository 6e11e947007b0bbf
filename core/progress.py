"""Levels done and the time left of a run, in the same words on both doors (SPEC §13).

The time left is the vertices still to do at the rate of the vertices done so far: levels differ
in size by orders of magnitude, so counting levels alone would promise too much after the
small ones.

    left = TimeLeft(levels=54, vertices=197_243)
    left.update(done=12, vertices=41_000)     # after each level, its vertices
    left.line()    # 'levels 12/54, 41,000 vertices, 20,500 vertices/s, about 8 s left'
"""
from __future__ import annotations

import time
from typing import Callable


class TimeLeft:
    """Levels and vertices done of a run, and the time left at the rate so far.

    Parameters
    ----------
    levels : levels of the run
    vertices : vertices of all of them
    clock : seconds now (``time.perf_counter``)
    """

    def __init__(self, levels: int, vertices: float, clock: Callable[[], float] = time.perf_counter):
        self.levels, self.vertices, self.clock = int(levels), float(vertices), clock
        self.done = 0
        self.seen = 0.0
        self.t0 = clock()

    def update(self, done: int, vertices: float = 0.0) -> None:
        """Level ``done`` is finished; it had ``vertices``."""
        self.done = int(done)
        self.seen += float(vertices)

    @property
    def rate(self) -> float:
        """Vertices per second so far."""
        return self.seen / max(self.clock() - self.t0, 1e-9)

    def left(self) -> float | None:
        """Seconds left (0 when done; None before the first vertex)."""
        if self.done >= self.levels:
            return 0.0
        rate = self.rate
        return max(self.vertices - self.seen, 0.0) / rate if rate > 0 else None

    def line(self) -> str:
        """``levels d/L, v vertices, r vertices/s, about s s left``."""
        out = f"levels {self.done}/{self.levels}, {self.seen:,.0f} vertices, {self.rate:,.0f} vertices/s"
        left = self.left()
        if self.done < self.levels and left is not None:
            out += f", about {_duration(left)} left"
        return out


def _duration(seconds: float) -> str:
    """``42 s``, ``3 min 20 s``, ``1 h 05 min``."""
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"
