"""The writer protocol: what a run hands its outputs, and when.

A writer is attached to a :class:`~warpflow.simulation.Simulation` with
``sim.attach(writer)``, which calls ``writer.open(view)`` once.  The run loop
then calls ``writer.write(view)`` whenever the absolute substep count is a
multiple of ``writer.every_steps`` (``None``: after every chunk, without
shaping the chunks), ``writer.flush()`` at the end of every ``run()`` call
(also when it fails) and ``writer.close()`` from ``sim.close()``.

Writers see the run only through a :class:`RunView`: read-only copies of the
state, the records accumulated since the previous output (force sums,
contact-stress sums, collision events; the simulation resets them after the
writers of an output step have run) and the last fluid profile.

:class:`ProgressBar` is the run's progress display as a writer.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Writer", "RunView", "ProgressBar"]


@runtime_checkable
class Writer(Protocol):
    """What the run loop calls; ``every_steps`` is read after :meth:`open`."""

    every_steps: int | None

    def open(self, run: "RunView") -> None: ...

    def write(self, run: "RunView") -> None: ...

    def flush(self) -> None: ...

    def close(self) -> None: ...


def write_due(writers, step: int, view) -> bool:
    """Call ``write(view)`` of each writer due at ``step`` (every chunk for ``every_steps = None``); True when
    one with an interval fired (the output interval then restarts)."""
    fired = False
    for w in writers:
        if w.every_steps is None or step % w.every_steps == 0:
            w.write(view)
            fired = fired or w.every_steps is not None
    return fired


class RunView:
    """Read-only view of a running simulation (every array returned is a float64 copy).

    Attributes:
        scene: the scene being run.
    """

    __slots__ = ("_sim",)

    def __init__(self, simulation):
        self._sim = simulation

    # -- identity and clock
    @property
    def scene(self):
        return self._sim.scene

    @property
    def step(self) -> int:
        """Substeps since the start."""
        return int(self._sim.step)

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self._sim.time)

    @property
    def dt(self) -> float:
        """Substep [s]."""
        return float(self._sim.model.dt)

    @property
    def target_step(self) -> int:
        """Substep at which the current ``run()`` call ends (the step itself outside a call)."""
        return int(self._sim.target_step)

    @property
    def mobile_count(self) -> int:
        return int(self._sim.model.mobile_count)

    @property
    def bed_count(self) -> int:
        return int(self._sim.model.bed_count)

    @property
    def device(self) -> str:
        return str(self._sim.model.device)

    @property
    def interval_steps(self) -> int:
        """Substeps summed in :meth:`force_sums` and :meth:`contact_stress_sums`."""
        return int(self._sim.step - self._sim.interval_start)

    # -- state
    def positions(self) -> np.ndarray:
        """Mobile particle centres (N, 2) [m]; x in [0, L)."""
        return self._sim.positions()

    def velocities(self) -> np.ndarray:
        """Mobile particle velocities (N, 2) [m/s]."""
        return self._sim.velocities()

    def spins(self) -> np.ndarray:
        """Mobile particle angular velocities (N,) [rad/s]."""
        return self._sim.spins()

    def image_counts(self) -> np.ndarray:
        """Periodic images crossed along x by each mobile particle (N,); unwrapped x = x + images L."""
        return self._sim.image_counts()

    def bed_positions(self) -> np.ndarray:
        """Bed particle centres (B, 2) [m]."""
        return np.array(self._sim.model.bed_positions, dtype=np.float64)

    # -- records since the previous output (only what the scene records)
    def forces(self) -> np.ndarray:
        """Force by source at the last substep, (N, 4, 2) [N] (output.forces)."""
        return self._sim.forces()

    def force_sums(self) -> np.ndarray:
        """Force by source summed over the substeps since the previous output, (N, 4, 2) [N]."""
        return self._sim.interval_force_sums()

    def contact_stress_sums(self) -> np.ndarray:
        """Love-Weber contact-stress share summed since the previous output, (N, 3) [N m]."""
        return self._sim.interval_contact_stress_sums()

    def collision_events(self) -> np.ndarray:
        """Collision events since the previous output (``records.COLLISION_DTYPE``)."""
        return self._sim.interval_collision_events()

    # -- fluid
    @property
    def fluid_profile(self):
        """The :class:`~warpflow.coupling.FluidProfile` of the last fluid update, or None."""
        coupler = self._sim.fluid
        return None if coupler is None else coupler.last

    def fluid_grid(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(layer centres, faces) [m] of the fluid grid, or None for a dry scene."""
        coupler = self._sim.fluid
        if coupler is None:
            return None
        return coupler.grid.cell_centres(), coupler.grid.face_heights()


def _format_duration(seconds: float) -> str:
    """Wall seconds as ``12 s``, ``3:04`` (min:s) or ``1:02:03`` (h:min:s); ``?`` when unknown."""
    if not math.isfinite(seconds) or seconds < 0:
        return "?"
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    minutes, s = divmod(seconds, 60)
    if minutes < 60:
        return f"{minutes}:{s:02d}"
    hours, minutes = divmod(minutes, 60)
    return f"{hours}:{minutes:02d}:{s:02d}"


def _format_rate(rate: float) -> str:
    """Simulated seconds per wall second, with its unit: ``4.2 ms simulated per wall second``."""
    if not math.isfinite(rate) or rate <= 0:
        return "rate: measuring"
    for scale, unit in ((1.0, "s"), (1e-3, "ms"), (1e-6, "us")):
        if rate >= scale:
            break
    return f"{rate / scale:.3g} {unit} simulated per wall second"


class ProgressBar:
    """The run's progress: simulated time done and total [s], the rate (simulated time per wall second, with its unit) and the wall time left.

    On a terminal (``stream.isatty()``) a tqdm bar on ``stream``; elsewhere one
    line every ``log_every`` wall seconds, through the ``warpflow.progress``
    logger once the command line has configured logging
    (:func:`warpflow.log.configure`), else printed on ``stream``.  The rate is
    measured from the end of the first chunk of a ``run()`` call on, so that
    Warp's compilation in that chunk does not distort it (before the second
    chunk it reads "measuring").  Updated after every chunk (``every_steps = None``).
    """

    every_steps = None

    def __init__(self, stream=None, log_every: float = 10.0):
        self.stream = stream if stream is not None else sys.stderr
        self.log_every = float(log_every)
        self._bar = None
        self._run = None
        self._first = 0
        self._t0 = 0.0
        self._reference = None  # (wall, simulated s done) at the end of the first chunk
        self._last_log = 0.0

    def open(self, run: RunView) -> None:
        self._run = run
        self._first = run.step  # the run's start: the first chunk counts in what is done

    def _start(self, run: RunView) -> None:
        if self._run is None:  # written to without open()
            self._first = run.step
        self._t0 = time.perf_counter()
        self._reference = None
        self._last_log = self._t0
        total = (run.target_step - run.step) * run.dt
        if hasattr(self.stream, "isatty") and self.stream.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=total, file=self.stream, unit_scale=False, dynamic_ncols=True, bar_format="{l_bar}{bar}|")
        else:
            self._bar = False

    def _rate(self, now: float, done: float) -> float:
        if self._reference is None:
            self._reference = (now, done)
            return math.nan
        wall, done0 = self._reference
        return (done - done0) / (now - wall) if now > wall and done > done0 else math.nan

    def _emit(self, line: str) -> None:
        from warpflow import log

        if log.is_configured():
            log.get_logger("progress").info(line)
        else:
            print(f"warpflow: {line}", file=self.stream, flush=True)

    def write(self, run: RunView) -> None:
        if self._bar is None:
            self._start(run)
        now = time.perf_counter()
        done = (run.step - self._first) * run.dt
        left = (run.target_step - run.step) * run.dt
        total = done + left
        rate = self._rate(now, done)
        eta = left / rate if rate > 0 else math.nan
        if self._bar:
            if now - self._last_log < 0.1 and left > 0:  # redraw at most ten times a second
                return
            self._last_log = now
            self._bar.n = done
            text = f"{done:.4g}/{total:.4g} s simulated, {_format_rate(rate)}, {_format_duration(eta)} left"
            self._bar.bar_format = "{l_bar}{bar}| " + text.replace("{", "{{").replace("}", "}}")
            self._bar.refresh()
        elif now - self._last_log >= self.log_every:
            self._last_log = now
            share = done / total if total > 0 else 1.0
            self._emit(f"t = {run.time:.4g} s: {done:.4g} of {total:.4g} s simulated ({share:.0%}), "
                       f"{_format_rate(rate)}, {_format_duration(eta)} left")

    def flush(self) -> None:
        if self._bar:
            self._bar.close()
        self._bar = None

    def close(self) -> None:
        self.flush()
