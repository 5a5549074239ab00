"""Observers of a run (libcosim's pattern): the loop hands each one the rows recorded and the
steps done after every chunk of steps; the recorder, the result writer, the real-time monitor,
the progress bar and the warnings are observers, and so can be a user's own.

An observer sees `started` once (after initialisation, before the first step), `advanced` after
the initial row and after every chunk, `finished` with the Result (it may fill in its part),
and `aborted` instead of `finished` when the run ends with an exception (clean up there)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Sequence, Union

import numpy as np

if TYPE_CHECKING:
    from hybridsim.cosim.simulation import Result, Simulation

__all__ = ["Observer", "Chunk", "MemoryRecorder", "ProgressBar", "RealtimeMonitor",
           "RealtimeStats", "WarningCollector"]


@dataclass
class Chunk:
    """What a chunk of steps produced. `time` and `values` are views into the loop's buffers:
    copy what you keep."""
    steps: int                       # steps completed since the start
    time: np.ndarray                 # the rows recorded in this chunk
    values: np.ndarray               # shape (len(time), len(names))
    lateness: np.ndarray | None      # real time: how late each step of the chunk ended, in s


class Observer:
    """Base class: every hook does nothing."""

    def started(self, sim: "Simulation", names: Sequence[str]) -> None:
        pass

    def advanced(self, chunk: Chunk) -> None:
        pass

    def finished(self, result: "Result") -> None:
        pass

    def aborted(self) -> None:
        pass


Keep = Union[Sequence[str], Callable[[Sequence[str]], Sequence[str]], None]


class MemoryRecorder(Observer):
    """Keeps recorded variables in memory: all of them (keep=None), the named ones, or those
    a function of the recorded names picks; the Result's time and values come from here."""

    def __init__(self, keep: Keep = None) -> None:
        self.keep = keep

    def started(self, sim: "Simulation", names: Sequence[str]) -> None:
        keep = self.keep(names) if callable(self.keep) else self.keep
        self.names = list(names) if keep is None else [n for n in keep if n in names]
        self._cols = np.array([list(names).index(n) for n in self.names], dtype=int)
        self._all = keep is None
        self._time: list[np.ndarray] = []
        self._values: list[np.ndarray] = []

    def advanced(self, chunk: Chunk) -> None:
        if len(chunk.time):
            self._time.append(chunk.time.copy())
            self._values.append(chunk.values.copy() if self._all
                                else chunk.values[:, self._cols])

    def finished(self, result: "Result") -> None:
        result.names = self.names
        result.time = np.concatenate(self._time) if self._time else np.zeros(0)
        result.values = (np.concatenate(self._values) if self._values
                         else np.zeros((0, len(self.names))))
        self._time, self._values = [], []


@dataclass
class RealtimeStats:
    """Deadline statistics of a paced run; lateness is how late a step ended after its
    deadline t0 + k h on the wall clock (negative: early)."""
    steps: int = 0
    overruns: int = 0                # steps that ended after their deadline
    max_lateness: float = 0.0        # s
    p99_lateness: float = 0.0        # s, 99th percentile
    p999_lateness: float = 0.0       # s, 99.9th percentile
    jitter: float = 0.0              # s, standard deviation of the lateness
    scheduling: str = "normal"       # SCHED_FIFO where the run could get it
    pacing: str = "spin"             # how it waited for the deadlines (Settings.pacing)

    @property
    def met_fraction(self) -> float:
        return 1.0 - self.overruns / self.steps if self.steps else 1.0


class RealtimeMonitor(Observer):
    """Lateness statistics in constant memory: a histogram of 1 us bins from -10 ms to
    +100 ms (percentiles to 1 us), exact maximum, count, mean and variance."""
    LO, HI, BIN = -10e-3, 100e-3, 1e-6

    def started(self, sim: "Simulation", names: Sequence[str]) -> None:
        self._sim = sim
        self._hist = np.zeros(int(round((self.HI - self.LO) / self.BIN)) + 2, dtype=np.int64)
        self._n, self._late, self._max = 0, 0, -math.inf
        self._sum = self._sum2 = 0.0

    def advanced(self, chunk: Chunk) -> None:
        """Cheap (about 0.1 ms for 10000 steps): it runs between chunks of a paced run,
        where every millisecond makes steps late."""
        x = chunk.lateness
        if x is None or not len(x):
            return
        bins = np.floor((x - self.LO) / self.BIN).astype(np.int64) + 1
        np.clip(bins, 0, len(self._hist) - 1, out=bins)
        counts = np.bincount(bins)   # as long as the latest step's bin, not the histogram
        self._hist[:len(counts)] += counts
        self._n += len(x)
        self._late += int(np.count_nonzero(x > 0))
        self._max = max(self._max, float(x.max()))
        self._sum += float(x.sum())
        self._sum2 += float(np.square(x).sum())   # not np.dot: BLAS may wake its threads

    def _percentile(self, q: float) -> float:
        rank = int(math.ceil(q * self._n))
        b = int(np.searchsorted(np.cumsum(self._hist), rank))
        return min(self.LO + b * self.BIN, self._max)  # upper edge of the bin

    def finished(self, result: "Result") -> None:
        if not self._n:
            result.realtime = RealtimeStats()
            return
        mean = self._sum / self._n
        result.realtime = RealtimeStats(
            self._n, self._late, self._max, self._percentile(0.99), self._percentile(0.999),
            math.sqrt(max(self._sum2 / self._n - mean * mean, 0.0)), self._sim.scheduling,
            self._sim.settings.pacing)


class WarningCollector(Observer):
    """The FMUs' warnings (fmi2Warning log messages) as 'component: message'."""

    def started(self, sim: "Simulation", names: Sequence[str]) -> None:
        self._components = sim.components

    def finished(self, result: "Result") -> None:
        out = []
        for name, comp in self._components.items():
            out += [f"{name}: {text}" for text in comp.warnings]
            if comp.dropped_warnings:
                out.append(f"{name}: ... {comp.dropped_warnings} more warnings")
        result.warnings = out


class ProgressBar(Observer):
    """A tqdm bar of steps (only worth it on a terminal; the CLI decides)."""

    def started(self, sim: "Simulation", names: Sequence[str]) -> None:
        from tqdm import tqdm
        self._bar = tqdm(total=sim.n_steps, unit="step", unit_scale=True, leave=False,
                         mininterval=0.5)
        self._done = 0

    def advanced(self, chunk: Chunk) -> None:
        self._bar.update(chunk.steps - self._done)
        self._done = chunk.steps

    def finished(self, result: "Result") -> None:
        self._bar.close()

    def aborted(self) -> None:
        self._bar.close()
