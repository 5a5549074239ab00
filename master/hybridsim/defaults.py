"""The defaults of hybridsim, in one place: the library's settings, the command line's options
and the generated SSP files all read them from here (a light module: the command line reads
it before numpy is imported). The paper's own figures (hub force, frequencies, stations) are
in `hybridsim.paper`.

| default | value | used by |
|---|---|---|
| `STEP` | 1e-3 s | `Settings.step`, `run --step`, `critical-delay --step` |
| `DIVERGENCE_BOUND` | 1e6 | `Settings.divergence_bound`, `run --divergence-bound` |
| `ALGORITHM` | jacobi | `Settings.algorithm`, `run --algorithm` |
| `ALGORITHMS` | jacobi, gauss-seidel | `run --algorithm` (`algorithms.ALGORITHMS`' keys) |
| `ENGINE` | kernel | `Simulation.run(engine=)`, `run --engine` |
| `ENGINES` | kernel, python | `Simulation.run(engine=)`, `run --engine` |
| `COMPENSATION_METHODS` | none, hold, poly1-3 | `run --compensation` (`COMPENSATORS`' keys) |
| `FALLBACK_STOP_TIME` | 1 s | a run of an SSD without a DefaultExperiment stop time |
| `COMPARE_STEP` | 1e-4 s | `CompareSettings.step`, `compare --step`, `demo --step` |
| `COMPARE_STOP_TIME` | 6 s | `CompareSettings.stop_time`, `compare --stop-time`, SSD stopTime |
| `MAST_MODES` | model, ideal, none | `CompareSettings.mast`, `compare --mast` (first: default) |
| `COUPLINGS` | midpoint, hold | `CompareSettings.coupling`, `compare --coupling` (ditto) |
| `COUPLING_MODES` | explicit, iterative | `Settings.coupling`, `run --coupling` (ditto) |
| `PACING_MODES` | spin, sleep | `Settings.pacing`, `run --pacing` (ditto) |
| `TOLERANCE` | 1e-8 | `Settings.tolerance`, `run --tolerance` (iterative coupling) |
| `MAX_ITERATIONS` | 50 | `Settings.max_iterations`, `run --max-iterations` |
| `SWEEP_STEPS` | 1e-3, 5e-4, 2.5e-4 s | `SweepSettings.steps`, `sweep --step` |
| `SWEEP_DELAYS` | 0, 1e-3, 2e-3 s | `SweepSettings.delays`, `sweep --delay` |
| `SWEEP_COMPENSATIONS` | none, poly1, poly2 | `SweepSettings.compensations`, `--compensation` |
| `SWEEP_STOP_TIME` | 2 s | `SweepSettings.stop_time`, `sweep --stop-time` |
| `CRITICAL_DELAY_STOP_TIME` | 20 s | `critical-delay --stop-time` |
| `CRITICAL_DELAY_MAX` | 0.5 s | `critical-delay --max-delay` |
| `CRITICAL_DELAY_RESOLUTION` | 2e-3 | `critical-delay --resolution` (bracket width / its top) |
"""
from __future__ import annotations

from typing import Final

__all__ = ["STEP", "DIVERGENCE_BOUND", "ALGORITHM", "ALGORITHMS", "ENGINE", "ENGINES",
           "COMPENSATION_METHODS", "FALLBACK_STOP_TIME",
           "MAST_MODES", "COUPLINGS", "COMPARE_STEP", "COMPARE_STOP_TIME", "COUPLING_MODES",
           "PACING_MODES", "TOLERANCE", "MAX_ITERATIONS", "SWEEP_STEPS", "SWEEP_DELAYS",
           "SWEEP_COMPENSATIONS", "SWEEP_STOP_TIME", "CRITICAL_DELAY_STOP_TIME",
           "CRITICAL_DELAY_MAX", "CRITICAL_DELAY_RESOLUTION"]

#: A run's communication step [s].
STEP: Final = 1e-3
#: A run stops (keeping its results) when a connection value passes this magnitude.
DIVERGENCE_BOUND: Final = 1e6
#: How the components are stepped: the default and the names of
#: `hybridsim.cosim.algorithms.ALGORITHMS` (here, so that the command line need not import it).
ALGORITHM: Final = "jacobi"
ALGORITHMS: Final = ("jacobi", "gauss-seidel")
#: The stepping loop: the C kernel or the Python reference loop; the default.
ENGINES: Final = ("kernel", "python")
ENGINE: Final = "kernel"
#: The names of `hybridsim.cosim.compensation.COMPENSATORS`.
COMPENSATION_METHODS: Final = ("none", "hold", "poly1", "poly2", "poly3")
#: The stop time [s] of a run whose SSD has no DefaultExperiment stop time.
FALLBACK_STOP_TIME: Final = 1.0
#: What stands between floor and seat in `compare`: the rig model, an ideal rig, nothing.
MAST_MODES: Final = ("model", "ideal", "none")
#: How `compare` passes the fed-back seat forces: extrapolated to mid-step, or held.
COUPLINGS: Final = ("midpoint", "hold")
#: `compare`'s communication step [s] and simulated time [s] (the paper's 2 s window, then
#: a steady window of the last whole periods covering 2 s); also the stop time of the
#: DefaultExperiment of every generated SSD.
COMPARE_STEP: Final = 1e-4
COMPARE_STOP_TIME: Final = 6.0
#: How `run` couples the components: each steps once per communication step (explicit), or
#: each step is repeated with FMU-state rollback until the coupling converges (iterative).
COUPLING_MODES: Final = ("explicit", "iterative")
#: How a `--realtime` run waits for a deadline: on the clock, spinning (a core kept busy;
#: under SCHED_FIFO only where the kernel's real-time throttle is off), or asleep under
#: SCHED_FIFO where allowed, spinning the last 30 us (200 us without it).
PACING_MODES: Final = ("spin", "sleep")
#: Iterative coupling: converged when every residual, scaled by its connection's largest
#: magnitude so far, is at most TOLERANCE; at most MAX_ITERATIONS iterations a step.
TOLERANCE: Final = 1e-8
MAX_ITERATIONS: Final = 50
#: `sweep`'s grid (communication steps [s], loop delays [s], compensations) and the
#: simulated time of each case [s].
SWEEP_STEPS: Final = (1e-3, 5e-4, 2.5e-4)
SWEEP_DELAYS: Final = (0.0, 1e-3, 2e-3)
SWEEP_COMPENSATIONS: Final = ("none", "poly1", "poly2")
SWEEP_STOP_TIME: Final = 2.0
#: `critical-delay`: simulated time of each run [s] (the growth is fitted over its second
#: half), the largest delay searched [s], and the bracket's width as a fraction of its top.
CRITICAL_DELAY_STOP_TIME: Final = 20.0
CRITICAL_DELAY_MAX: Final = 0.5
CRITICAL_DELAY_RESOLUTION: Final = 2e-3
