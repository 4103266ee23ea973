"""Plain progress lines with rate and ETA for the long commands (``train``, ``evaluate``, ``tune``, ``campaign run``).

A rich/tqdm bar redraws one terminal line and shows nothing useful in a log file (``nohup``, CI, a cluster job), so
every long command prints whole lines instead, flushed as they are written: units done of the total, the rate, the time
elapsed and the estimated time left (remaining units at the rate measured so far). :class:`Rate` is the arithmetic;
:class:`TrainProgressCallback` prints it for an SB3 ``learn`` at most every ``every_s`` seconds and at each tenth of
the steps.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from typing import IO

from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["Rate", "TrainProgressCallback", "format_duration"]


def format_duration(seconds: float | None) -> str:
    """``h:mm:ss`` (``?`` for an unknown or infinite duration)."""
    if seconds is None or not math.isfinite(seconds):
        return "?"
    s = max(0, round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


class Rate:
    """Progress of a job of ``total`` units, timed from construction (``done`` units already there, e.g. a resume).

    The rate counts only the units done since construction, so a resumed job's ETA is not flattered by its past.
    """

    def __init__(self, total: float, done: float = 0.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.total, self.start_done, self.clock = float(total), float(done), clock
        self.t0 = clock()

    def elapsed(self) -> float:
        return self.clock() - self.t0

    def per_s(self, done: float) -> float | None:
        """Units per second since construction (None before any unit or any time)."""
        dt, dn = self.elapsed(), float(done) - self.start_done
        return dn / dt if dt > 0 and dn > 0 else None

    def eta_s(self, done: float) -> float | None:
        """Seconds left at the measured rate (0 when done; None while no rate is measured)."""
        if done >= self.total:
            return 0.0
        rate = self.per_s(done)
        return (self.total - float(done)) / rate if rate else None

    def describe(self, done: float, unit: str) -> str:
        """``1200/150000 steps (0.8%), 310 steps/s, elapsed 0:00:04, ETA 0:08:00``."""
        pct = 100.0 * float(done) / self.total if self.total > 0 else 100.0
        rate = self.per_s(done)
        speed = f"{rate:.3g} {unit}/s" if rate is not None and rate >= 1 else None
        if speed is None and rate is not None:
            speed = f"{1.0 / rate:.3g} s per {unit.rstrip('s')}"
        return (
            f"{int(done)}/{int(self.total)} {unit} ({pct:.1f}%), {speed or 'rate ?'}, "
            f"elapsed {format_duration(self.elapsed())}, ETA {format_duration(self.eta_s(done))}"
        )


class TrainProgressCallback(BaseCallback):
    """``[train] <steps>/<total> steps (..%), <rate> steps/s, elapsed .., ETA ..`` lines during ``learn``.

    A line is printed when ``every_s`` seconds have passed since the last one or another tenth of the steps is done,
    whichever comes first, and once at the end of training; ``stream`` defaults to stdout (looked up when printing,
    so a redirected or captured stdout gets the lines).
    """

    def __init__(self, every_s: float = 60.0, stream: IO[str] | None = None, prefix: str = "[train]") -> None:
        super().__init__(0)
        self.every_s, self.stream, self.prefix = float(every_s), stream, prefix
        self.rate: Rate | None = None
        self._last_t = 0.0
        self._next_steps = 0
        self._tenth = 1

    def _print(self, text: str) -> None:
        print(f"{self.prefix} {text}", file=self.stream or sys.stdout, flush=True)

    def _on_training_start(self) -> None:
        total = int(self.locals.get("total_timesteps", 0))  # the absolute target, as SB3's own progress bar reads it
        self.rate = Rate(total, done=self.model.num_timesteps)
        self._tenth = max(1, (total - self.model.num_timesteps) // 10)
        self._next_steps = self.model.num_timesteps + self._tenth
        self._last_t = self.rate.elapsed()

    def _on_step(self) -> bool:
        assert self.rate is not None
        n = self.model.num_timesteps
        now = self.rate.elapsed()
        if n >= self._next_steps or now - self._last_t >= self.every_s:
            self._print(self.rate.describe(n, "steps"))
            self._last_t = now
            while self._next_steps <= n:
                self._next_steps += self._tenth
        return True

    def _on_training_end(self) -> None:
        if self.rate is not None:
            self._print(self.rate.describe(self.model.num_timesteps, "steps") + " (end of training)")
