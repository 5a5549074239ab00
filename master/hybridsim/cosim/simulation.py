"""Running an SSP system: settings, set-up of components and links, the stepping loop in
chunks (in the C kernel, or in Python as the reference), its observers, optional real-time
pacing, and the handling of failures and interruptions (the results so far are kept).
"""
from __future__ import annotations

import contextlib
import fnmatch
import math
import os
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator, Protocol, Sequence

import numpy as np

from hybridsim import defaults
from hybridsim.cosim.algorithms import Algorithm, Iterative, make_algorithm
from hybridsim.cosim.compensation import Hold, make_compensator
from hybridsim.cosim.component import FMUComponent, UnpackedFMU
from hybridsim.cosim.connectors import check_connectors
from hybridsim.cosim.exchange import Link, RealBatch
from hybridsim.cosim.observers import (Chunk, Keep, MemoryRecorder, Observer, ProgressBar,
                                       RealtimeMonitor, RealtimeStats, WarningCollector)
from hybridsim.cosim.values import start_values
from hybridsim.defaults import COUPLING_MODES
from hybridsim.errors import (ConfigurationError, ConvergenceError, DivergenceError,
                              FMUCallError, HybridsimError)
from hybridsim.ssp.model import Connection, SystemDescription
from hybridsim.ssp.reader import open_system
from hybridsim.tempfiles import run_folder

__all__ = ["Settings", "Simulation", "Observer", "Result", "RealtimeStats", "match_connections",
           "realtime_priority", "wants_fifo", "spin_time",
           "connection_ends", "format_matches", "Matches", "run_system", "ENGINES"]

ENGINES = defaults.ENGINES
MAX_STEPS = 2 ** 40            # t0 + k h stays exact to far below h; 1e12 steps is years anyway
MAX_DELAY_SAMPLES = 10 ** 7    # history kept per delayed connection: 80 MB
CHUNK_STEPS = 4096             # steps per chunk between observer calls (about 1-20 ms)
REALTIME_CHUNK = 1.0           # s of simulated time per chunk when paced (observers take time)
RT_PRIORITY = 20               # SCHED_FIFO priority of a paced run (1-99; IRQ threads use 50)


@dataclass
class Settings:
    """What defines a run; every field but start_time has a command-line option of the same
    name (errors name the field, the command line shows its option)."""
    step: float = defaults.STEP
    stop_time: float | None = None           # default: the SSD's DefaultExperiment, else 1 s
    start_time: float | None = None
    algorithm: str = defaults.ALGORITHM
    delays: dict[str, float] = field(default_factory=dict)        # connection pattern -> s
    compensation: dict[str, str] = field(default_factory=dict)    # pattern -> method[:horizon]
    # "component.variable" -> value: text is read by the variable's declared type
    parameters: dict[str, object] = field(default_factory=dict)
    parameter_sets: list[tuple[str | None, Path]] = field(default_factory=list)
    record: list[str] | None = None          # "component.variable" patterns; None: all outputs
    record_every: int = 1
    realtime: bool = False
    pacing: str = defaults.PACING_MODES[0]   # of a realtime run: "spin" or "sleep"
    divergence_bound: float = defaults.DIVERGENCE_BOUND
    coupling: str = COUPLING_MODES[0]        # or "iterative": steps repeated with rollback
    iterate: list[str] | None = None         # iterated connection patterns; None: feedthrough
    tolerance: float = defaults.TOLERANCE    # of the iteration, on residuals scaled per signal
    max_iterations: int = defaults.MAX_ITERATIONS

    def check(self) -> None:
        """Refuses the values that no system can run with (before anything is opened)."""
        if not (self.step > 0 and math.isfinite(self.step)):
            raise ConfigurationError(f"must be a positive number of seconds (got {self.step})",
                                     "step")
        for name in ("stop_time", "start_time"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise ConfigurationError(f"must be a finite number of seconds (got {value})",
                                         name)
        if self.pacing not in defaults.PACING_MODES:
            raise ConfigurationError(f"'{self.pacing}': use one of "
                                     f"{', '.join(defaults.PACING_MODES)}", "pacing")
        if self.record_every < 1:
            raise ConfigurationError(f"must be at least 1 (got {self.record_every})",
                                     "record_every")
        if not (self.divergence_bound > 0 and math.isfinite(self.divergence_bound)):
            raise ConfigurationError(f"must be a positive, finite magnitude (got "
                                     f"{self.divergence_bound})", "divergence_bound")
        if self.coupling not in COUPLING_MODES:
            raise ConfigurationError(f"'{self.coupling}': use one of "
                                     f"{', '.join(COUPLING_MODES)}", "coupling")
        if self.iterate is not None and self.coupling != "iterative":
            raise ConfigurationError("names the connections of iterative coupling: set "
                                     "coupling to 'iterative'", "iterate")
        if self.coupling == "iterative":
            if self.algorithm != "jacobi":
                raise ConfigurationError("iterative coupling repeats the Jacobi step: set "
                                         "algorithm to 'jacobi'", "coupling")
            if not (self.tolerance > 0 and math.isfinite(self.tolerance)):
                raise ConfigurationError(f"must be a positive number (got {self.tolerance})",
                                         "tolerance")
            if self.max_iterations < 1:
                raise ConfigurationError(f"must be at least 1 (got {self.max_iterations})",
                                         "max_iterations")


@dataclass
class Result:
    """Recorded time series (those kept in memory) and what happened."""
    time: np.ndarray
    names: list[str]
    values: np.ndarray                       # shape (len(time), len(names))
    settings: Settings
    system: str
    guids: dict[str, str]
    wall_time: float
    error: Exception | None = None
    realtime: RealtimeStats | None = None
    warnings: list[str] = field(default_factory=list)   # "component: message", from the FMUs
    steps: int = 0                           # steps completed
    end_time: float = 0.0                    # the time reached (t0 + steps h)
    recorded: list[str] = field(default_factory=list)   # every recorded variable
    output: Path | None = None               # the results file, if one was written
    iterations: dict[str, float] | None = None   # iterative coupling: per-step counts
    matched: Matches = field(default_factory=dict)   # what each connection pattern matched

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.values[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"'{name}' was not recorded (recorded: {', '.join(self.names)})"
                           ) from None


def connection_ends(c: Connection) -> tuple[str, str]:
    """The source and target ends of a connection, 'component.variable' each."""
    return f"{c.start_element}.{c.start_connector}", f"{c.end_element}.{c.end_connector}"


def match_connections(connections: Sequence[Connection], pattern: str,
                      setting: str | None = None) -> list[int]:
    """The connections a glob pattern names. 'SRC->DST' matches the source end against SRC
    and the target end against DST, as written; any other pattern matches the target end
    (the input the connection feeds) alone, so 'seat_pilot.base.*' is the floor motion into
    the seat and never the seat's force leaving it. A pattern that matches nothing is an
    error (naming `setting`)."""
    src, arrow, dst = pattern.partition("->")
    hits = []
    for i, c in enumerate(connections):
        start, end = connection_ends(c)
        if (fnmatch.fnmatchcase(start, src) and fnmatch.fnmatchcase(end, dst) if arrow
                else fnmatch.fnmatchcase(end, pattern)):
            hits.append(i)
    if not hits:
        names = "\n  ".join(c.name for c in connections)
        raise ConfigurationError(f"no connection matches '{pattern}' (a pattern matches the "
                                 "target end, or 'SOURCE->TARGET' both ends); the connections "
                                 f"are:\n  {names}", setting)
    return hits


Matches = dict[str, dict[str, list[str]]]   # setting -> pattern -> connection names


def format_matches(matched: Matches) -> str:
    """What each connection pattern matched, a line per pattern."""
    return "\n".join(f"{setting} '{pattern}': {', '.join(names)}"
                     for setting, patterns in matched.items()
                     for pattern, names in patterns.items())


class PythonStepper:
    """The reference loop: the algorithm's programmes interpreted in Python, recording by
    batched fmi2GetReal. Same interface as the kernel's stepper (`hybridsim.cosim.kernel`)."""

    def __init__(self, sim: "Simulation", names: list[str]) -> None:
        self.sim = sim
        self._start: float | None = None
        by_comp: dict[str, list[str]] = {}
        for n in names:
            comp, _, var = n.partition(".")
            by_comp.setdefault(comp, []).append(var)
        self._readers = [RealBatch(sim.components[c], vs) for c, vs in by_comp.items()]
        order = [f"{r.comp.name}.{v}" for r in self._readers for v in r.names]
        self._perm = np.array([order.index(n) for n in names], dtype=int)

    def initialize(self) -> None:
        self.sim.algorithm.initialize(self.sim.t0)

    def record(self, t: float, row: np.ndarray) -> None:
        row[:] = np.concatenate([r.read() for r in self._readers])[self._perm]

    def start_clock(self, spin: float) -> None:
        """Real time from now: step k must end by now + k h."""
        self._start = time.perf_counter()

    def run(self, k0: int, n: int, buf: "_Buffers",
            stop: "_StopFlag") -> tuple[int, int, HybridsimError | None]:
        """Steps k0+1 .. k0+n; returns (steps done, rows recorded, the failure or None)."""
        sim, h, every = self.sim, self.sim.settings.step, self.sim.settings.record_every
        start = self._start
        done = rows = 0
        try:
            for k in range(k0, k0 + n):
                if stop.reason:
                    break
                sim.algorithm.do_step(sim.t0 + k * h, h)
                if (k + 1) % every == 0:
                    t_next = sim.t0 + (k + 1) * h
                    buf.time[rows] = t_next
                    self.record(t_next, buf.values[rows])
                    rows += 1
                if start is not None:
                    buf.lateness[done] = _pace(start + (k + 1) * h)
                done += 1
        except (DivergenceError, FMUCallError, ConvergenceError) as e:
            return done, rows, e
        return done, rows, None

    def close(self) -> None:
        pass

    def chunks(self, k0: int, n: int, chunk: int, buf: "_Buffers", stop: "_StopFlag"
               ) -> Iterator[tuple[int, int, HybridsimError | None, "_Buffers"]]:
        """Steps k0+1 .. k0+n in chunks: (steps, rows, failure or None, their buffers) each."""
        return run_chunks(self, k0, n, chunk, buf, stop)


class Stepper(Protocol):
    """What steps a run: PythonStepper here, KernelStepper in kernel.py."""

    def run(self, k0: int, n: int, buf: "_Buffers",
            stop: "_StopFlag") -> tuple[int, int, HybridsimError | None]: ...


def run_chunks(stepper: Stepper, k0: int, n: int, chunk: int,
               buf: "_Buffers", stop: "_StopFlag"
               ) -> Iterator[tuple[int, int, HybridsimError | None, "_Buffers"]]:
    """Steps k0+1 .. k0+n a chunk a call, in this thread, until a failure or a stop."""
    steps = 0
    while steps < n and not stop.reason:
        done, rows, error = stepper.run(k0 + steps, min(chunk, n - steps), buf, stop)
        steps += done
        yield done, rows, error, buf
        if error is not None:
            return


class _Buffers:
    """The rows of one chunk."""

    def __init__(self, steps: int, every: int, columns: int) -> None:
        self.steps, self.every = steps, every
        rows = steps // every + 1
        self.time = np.zeros(rows)
        self.values = np.zeros((rows, columns))
        self.lateness = np.zeros(steps)

    def like(self) -> "_Buffers":
        return _Buffers(self.steps, self.every, self.values.shape[1])


class _StopFlag:
    """Set by SIGINT or SIGTERM during a run: the loop stops after the chunk (or step) and
    the results so far are kept, as for a failure."""

    def __init__(self) -> None:
        self.reason = ""

    @contextlib.contextmanager
    def catching(self) -> Iterator["_StopFlag"]:
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        names = {signal.SIGINT: "Ctrl-C", signal.SIGTERM: "SIGTERM"}

        def handler(signum: int, frame: object) -> None:
            self.reason = names[signum]

        previous = {sig: signal.signal(sig, handler) for sig in names}
        try:
            yield self
        finally:
            for sig, h in previous.items():
                signal.signal(sig, h)


class Simulation:
    """One run of a system with given settings. Use as a context manager (frees the FMUs)."""

    def __init__(self, system: SystemDescription, settings: Settings,
                 workdir: Path | None = None) -> None:
        self.system, self.settings = system, settings
        self.scheduling = "normal"    # of the stepping thread in the last run
        s = settings
        s.check()
        self.t0 = system.start_time if s.start_time is None else s.start_time
        stop = s.stop_time if s.stop_time is not None else (
            system.stop_time if system.stop_time is not None else defaults.FALLBACK_STOP_TIME)
        if not (math.isfinite(self.t0) and math.isfinite(stop)):
            raise ConfigurationError(f"start time {self.t0} s and stop time {stop} s must be "
                                     "finite", "stop_time")
        if not stop > self.t0:
            raise ConfigurationError(f"{stop} s is not after the start time {self.t0} s",
                                     "stop_time")
        ratio = (stop - self.t0) / s.step + 1e-9   # inf for 1e300 s in steps of 1e-300 s
        steps = math.floor(ratio) if ratio <= MAX_STEPS else ratio
        if steps < 1:
            raise ConfigurationError(f"{s.step:g} s is longer than the run from {self.t0:g} s "
                                     f"to {stop:g} s: no step would be taken", "step")
        if steps > MAX_STEPS:
            raise ConfigurationError(f"{stop - self.t0:g} s in steps of {s.step:g} s is "
                                     f"{steps:.3g} steps, more than the {MAX_STEPS:.3g} the "
                                     "master runs (time t0 + k h would lose its resolution); "
                                     "shorten the run or lengthen the step", "step")
        self.n_steps = int(steps)
        self.stop_time = self.t0 + self.n_steps * s.step
        self.components: dict[str, FMUComponent] = {}
        self._unpacked: dict[Path, UnpackedFMU] = {}
        self._folder = run_folder("fmus", workdir)
        try:
            for name, comp in system.components.items():
                source = Path(comp.source).resolve()
                if source not in self._unpacked:   # each FMU file extracted once per run
                    self._unpacked[source] = UnpackedFMU(source, self._folder.path,
                                                         comp.shown_source or None)
                self.components[name] = FMUComponent(name, self._unpacked[source])
            check_connectors(system, {n: c.variables for n, c in self.components.items()})
            self.links = self._make_links()
            self.algorithm = self._make_algorithm()
        except BaseException:
            self.close()
            raise

    # -- set-up ---------------------------------------------------------------------------------

    def _match(self, setting: str, patterns: Iterable[str]) -> dict[str, list[int]]:
        """Connection indices per pattern of a setting, kept by name in `matched`."""
        conns = self.system.connections
        hits = {p: match_connections(conns, p, setting) for p in patterns}
        if hits:
            self.matched[setting] = {p: [conns[i].name for i in idx] for p, idx in hits.items()}
        return hits

    def _make_links(self) -> list[Link]:
        s, conns = self.settings, self.system.connections
        delay = [0.0] * len(conns)
        comp: list[str | None] = [None] * len(conns)
        self.matched: Matches = {}
        for pattern, tau in s.delays.items():
            if not (tau >= 0 and math.isfinite(tau)):
                raise ConfigurationError(f"{pattern}={tau}: a delay is a finite number of "
                                         "seconds, >= 0", "delays")
            if tau / s.step > MAX_DELAY_SAMPLES:
                raise ConfigurationError(f"{pattern}={tau:g}: {tau / s.step:.3g} steps of "
                                         f"{s.step:g} s, more history than the "
                                         f"{MAX_DELAY_SAMPLES:.0e} steps a delay line keeps",
                                         "delays")
        for pattern, idx in self._match("delays", s.delays).items():
            for i in idx:
                delay[i] = s.delays[pattern]
        for pattern, idx in self._match("compensation", s.compensation).items():
            for i in idx:
                comp[i] = s.compensation[pattern]
        self._iterated = None
        if s.iterate is not None:
            self._iterated = sorted({i for idx in self._match("iterate", s.iterate).values()
                                     for i in idx})
        links = []
        for i in range(len(conns)):
            compensator = make_compensator(comp[i], delay[i], s.step) if comp[i] else Hold()
            links.append(Link(self.t0, s.step, delay[i], compensator))
        return links

    def _make_algorithm(self) -> Algorithm:
        s = self.settings
        if s.coupling == "explicit":
            return make_algorithm(s.algorithm)
        for name, comp in self.components.items():
            if not comp.model_description.coSimulation.canGetAndSetFMUstate:
                raise ConfigurationError(f"rolls the FMUs back to their state at each step; "
                                         f"{name} ({comp.fmu_path.name}) cannot get and set its "
                                         "state", "coupling")
        return Iterative(s.tolerance, s.max_iterations, self._iterated)

    def parameter_values(self) -> dict[str, list[tuple[str, object]]]:
        """Start values per component, checked and converted (`start_values`)."""
        return start_values(self.system, {n: c.variables for n, c in self.components.items()},
                            self.settings.parameter_sets, self.settings.parameters)

    def recorded_names(self) -> list[str]:
        patterns = self.settings.record
        names = []
        for cname, comp in self.components.items():
            for v in comp.variables.values():
                full = f"{cname}.{v.name}"
                if v.type != "Real":
                    continue
                if patterns is None:
                    if v.causality == "output":
                        names.append(full)
                elif any(fnmatch.fnmatchcase(full, p) for p in patterns):
                    names.append(full)
        if patterns is not None and not names:
            raise ConfigurationError(f"{' '.join(patterns)} matches no Real variable", "record")
        return names

    # -- running --------------------------------------------------------------------------------

    def run(self, observers: Iterable[Observer] = (), keep: Keep = None,
            engine: str | None = None) -> Result:
        """Runs to the stop time, or until a failure or a stop by SIGINT/SIGTERM; returns what
        was recorded either way. `keep`: the recorded variables the Result holds in memory
        (None: all, or a list, or a function of the recorded names; a ResultWriter among the
        observers streams every one to disk). `engine`:
        'kernel' (the C stepping kernel) or 'python' (the reference loop); both give
        bit-identical results. None: the kernel, or for iterative coupling (which rolls FMU
        states back, and so runs in Python only) the Python loop."""
        s = self.settings
        iterative = s.coupling == "iterative"
        engine = engine or ("python" if iterative else defaults.ENGINE)
        if engine not in ENGINES:
            raise ConfigurationError(f"unknown engine '{engine}' (known: {', '.join(ENGINES)})",
                                     "engine")
        if engine == "kernel" and iterative:
            raise ConfigurationError("iterative coupling repeats each step after rolling the "
                                     "FMUs back (fmi2SetFMUstate), which the C stepping kernel "
                                     "does not do: run it on the Python loop (engine 'python')",
                                     "coupling")
        for name, items in self.parameter_values().items():
            self.components[name].initialize(self.t0, items)
        self.links = self._make_links()   # fresh delay lines and compensators for every run
        self.algorithm.setup(self.components, self.system.connections, self.links,
                             s.divergence_bound)
        names = self.recorded_names()
        if engine == "kernel":
            from hybridsim.cosim.kernel import KernelStepper
            stepper: PythonStepper = KernelStepper(self, names)  # type: ignore[assignment]
        else:
            stepper = PythonStepper(self, names)
        every = s.record_every
        chunk = max(1, int(round(REALTIME_CHUNK / s.step))) if s.realtime else CHUNK_STEPS
        buf = _Buffers(min(chunk, self.n_steps), every, len(names))
        obs: list[Observer] = [MemoryRecorder(keep), WarningCollector()]
        if s.realtime:
            obs.append(RealtimeMonitor())
        obs += list(observers)
        error: HybridsimError | None = None
        steps = 0
        stop = _StopFlag()
        wall0 = time.perf_counter()
        try:
            for ob in obs:
                ob.started(self, names)
            with stop.catching():
                try:
                    stepper.initialize()
                    buf.time[0] = self.t0
                    stepper.record(self.t0, buf.values[0])
                except (DivergenceError, FMUCallError) as e:
                    error = e
                else:
                    self._advanced(obs, Chunk(0, buf.time[:1], buf.values[:1], None))
                with realtime_priority(s.realtime and wants_fifo(s.pacing)) as fifo:
                    self.scheduling = "SCHED_FIFO" if fifo else "normal"
                    if s.realtime:
                        stepper.start_clock(spin_time(s.pacing, s.step, fifo))
                    if error is None:
                        for done, rows, error, b in stepper.chunks(0, self.n_steps, chunk, buf,
                                                                   stop):
                            steps += done
                            self._advanced(obs, Chunk(steps, b.time[:rows], b.values[:rows],
                                                      b.lateness[:done] if s.realtime else None))
            if stop.reason and error is None and steps < self.n_steps:
                error = HybridsimError(f"interrupted after t = {self.t0 + steps * s.step:.6g} s "
                                       f"({stop.reason}); the results up to then are kept")
        except BaseException:
            for ob in obs:
                ob.aborted()
            raise
        finally:
            stepper.close()
        result = Result(np.zeros(0), [], np.zeros((0, 0)), s, self.system.name,
                        {c: comp.guid for c, comp in self.components.items()},
                        time.perf_counter() - wall0, error, None, [], steps,
                        self.t0 + steps * s.step, names, matched=self.matched,
                        iterations=(self.algorithm.stats() if isinstance(self.algorithm, Iterative)
                                    else None))
        for ob in obs:
            ob.finished(result)
        return result

    @staticmethod
    def _advanced(observers: Sequence[Observer], chunk: Chunk) -> None:
        for ob in observers:
            ob.advanced(chunk)

    def close(self) -> None:
        for comp in self.components.values():
            comp.close()
        self.components = {}
        for u in self._unpacked.values():
            u.close()
        self._unpacked = {}
        self._folder.cleanup()

    def __enter__(self) -> "Simulation":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def run_system(path: str | Path, settings: Settings, search: Sequence[Path] = (), *,
               observers: Iterable[Observer] = (), keep: Keep = None,
               progress: bool = False, engine: str | None = None) -> Result:
    """Opens an .ssd or .ssp, runs it with the settings and frees everything again.
    `progress`: a progress bar (on a terminal); `observers`, `keep`, `engine`: as for
    Simulation.run."""
    settings.check()
    observers = list(observers) + ([ProgressBar()] if progress else [])
    with open_system(path, search) as system, Simulation(system, settings) as sim:
        return sim.run(observers, keep, engine)


def rt_throttle_off() -> bool:
    """Whether real-time tasks may take a whole core (sched_rt_runtime_us = -1): otherwise
    Linux stops a spinning SCHED_FIFO task for 50 ms of every second."""
    try:
        return Path("/proc/sys/kernel/sched_rt_runtime_us").read_text().strip() == "-1"
    except OSError:
        return False


def wants_fifo(pacing: str) -> bool:
    """Whether a paced run asks for SCHED_FIFO: when it sleeps, or spins with the throttle off."""
    return pacing == "sleep" or rt_throttle_off()


def spin_time(pacing: str, step: float, fifo: bool) -> float:
    """How long before each deadline a paced run spins [s]: the whole step, or after a sleep
    30 us under SCHED_FIFO, 200 us without (a normal thread wakes later)."""
    return step if pacing == "spin" else 30e-6 if fifo else 200e-6


@contextlib.contextmanager
def realtime_priority(wanted: bool) -> Iterator[bool]:
    """Real-time scheduling (SCHED_FIFO) for the stepping thread where allowed (root, or
    CAP_SYS_NICE): the OS then runs it before ordinary processes. Restored afterwards."""
    if not wanted or not hasattr(os, "SCHED_FIFO"):
        yield False
        return
    try:
        old = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(RT_PRIORITY))
    except OSError:
        yield False
        return
    try:
        yield True
    finally:
        os.sched_setscheduler(0, *old)


def _pace(deadline: float) -> float:
    """Waits for the wall-clock deadline of a step; returns how late the step finished."""
    now = time.perf_counter()
    late = now - deadline
    if late < 0:
        if -late > 1e-3:
            time.sleep(-late - 5e-4)
        while time.perf_counter() < deadline:
            pass
    return late
