"""The run loop: one chunk at a time, the only place the order of a step is written.

One chunk::

    if the last chunk flagged a rebuild: rebuild the Verlet lists
    repeat K times (one captured graph; on CPU from 4096 particles one block range per thread):
        dem_substep(state_in -> state_out); swap     # contacts, gravity, drag, integrate
    check the flags (instability, history overflow, stale list; rebuild due);
        a collision-event overflow grows the buffer and replays the chunk
    every fluid.update_interval substeps: layer averages -> Newton solve -> upload U(y)
    every writer's interval: writer.write(view); then the interval records restart

A particle flags a rebuild once it has moved skin/4 and, at its speed, would pass
skin/2 before the next chunk ends.  K divides the fluid update interval and every
writer's interval, and a chunk ends on the next multiple of them, so that the
fluid and the writers fire on chunk boundaries whatever earlier calls did.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import warp as wp

from warpflow import diagnosis
from warpflow.coupling import FluidCoupler, fluid_struct
from warpflow.interrupts import TORN_MESSAGE, Interrupts, between_chunks
from warpflow.kernels.layout import FLAG_REBUILD, FLAG_SLOTS, FLAG_STALE, FLAG_UNSTABLE
from warpflow.model import Model
from warpflow.neighbours import NeighbourList
from warpflow.records import COLLISION_DTYPE, Records, RunStatus, SimulationError
from warpflow.scene import Scene
from warpflow.stepper import Stepper
from warpflow.writers import ProgressBar, RunView, write_due


__all__ = ["Simulation", "RunResult", "RunStatus", "SimulationError", "COLLISION_DTYPE"]


@dataclass(frozen=True)
class RunResult:
    """What one call to :meth:`Simulation.run` did (every count and time is of this call).

    Attributes:
        status: how it ended.
        message: a sentence for humans.
        steps: substeps done by this call.
        simulated_time: simulated time at the end [s].
        wall_time: wall seconds of this call (including any compilation).
        rebuilds: Verlet list rebuilds.
        candidate_regrowths: candidate-buffer reallocations.
        event_regrowths: collision-event buffer reallocations (each replays a chunk).
        fluid_solves: Newton solves of the fluid.
        fluid_iterations: Newton iterations summed over those solves.
        timings: wall seconds by part ("dem", "rebuild", "fluid", "output").
        outputs: where writers put their data.
    """

    status: RunStatus
    message: str
    steps: int
    simulated_time: float
    wall_time: float
    rebuilds: int
    candidate_regrowths: int
    fluid_solves: int
    fluid_iterations: int
    timings: dict = field(default_factory=dict)
    outputs: tuple = ()
    event_regrowths: int = 0

    @property
    def success(self) -> bool:
        return self.status is RunStatus.FINISHED


class Simulation:
    """A scene being run.

    Args:
        scene: the validated scene.
        device: overrides ``scene.numerics.device``.
        check_stability: the in-kernel instability check (non-finite state,
            overlap > 10 % of d); on by default, off only to measure its cost.

    Attributes:
        model: constants on the device (read-only).
        state: the current state (``state_in`` of the next substep).
        step: substeps done since the start.
        fluid: the :class:`~warpflow.coupling.FluidCoupler`, or None for a dry scene.
        counters, timings: cumulative over the simulation's life.
    """

    def __init__(self, scene: Scene, device: str | None = None, check_stability: bool = True):
        self.scene = scene
        self.model = m = Model(scene, device)
        self._buffers = (m.state(), m.state())
        self.state = self._buffers[0]
        self.step = 0
        self.target_step = 0
        self.writers: list = []
        self.view = RunView(self)
        self.neighbours = NeighbourList(m)
        self.records = Records(m)
        self.fluid = FluidCoupler(m) if scene.fluid is not None else None
        self.stepper = Stepper(m, self.neighbours, self.records, self.fluid.struct if self.fluid else fluid_struct(m), check_stability)
        # a replay copy of the chunk's first state, only where a chunk may be replayed (event overflow)
        self._replay = m.state() if scene.output.collisions else None
        self._rebuild_due = True
        self._interrupts = Interrupts()  # of the last run() call: torn when a second Ctrl-C stopped a chunk midway
        self._events: list = []
        self._events_pending = 0  # events the last chunk emitted
        self._interval_cache: dict = {}
        self._interval_restored = False
        self._initial_written: set[int] = set()
        self.interval_start = 0
        self.counters = {"rebuilds": 0, "candidate_regrowths": 0, "event_regrowths": 0, "fluid_solves": 0, "fluid_iterations": 0}
        self.timings = {"dem": 0.0, "rebuild": 0.0, "fluid": 0.0, "output": 0.0}

    # ------------------------------------------------------------------ state (float64 copies)
    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return self.step * self.model.dt

    def positions(self) -> np.ndarray:
        """Mobile particle centres (N, 2) [m]."""
        return self.state.positions.numpy()[: self.model.mobile_count].astype(np.float64)

    def velocities(self) -> np.ndarray:
        """Mobile particle velocities (N, 2) [m/s]."""
        return self.state.velocities.numpy()[: self.model.mobile_count].astype(np.float64)

    def spins(self) -> np.ndarray:
        """Mobile particle angular velocities (N,) [rad/s]."""
        return self.state.spins.numpy()[: self.model.mobile_count].astype(np.float64)

    def image_counts(self) -> np.ndarray:
        """Periodic images crossed along x by each mobile particle since the start (N,) int32."""
        return self.records.images.numpy()[: self.model.mobile_count].copy()

    def contacts(self) -> dict:
        """``{(i, j): (e_n, e_s)}`` [N] for every contact slot in use."""
        m = self.model
        count = self.state.contact_count.numpy()
        history = m.rows(self.state.history.numpy(), m.slot_capacity)
        partner, en, es = history["partner"], history["spring_n"], history["spring_s"]
        return {(i, int(partner[i, k])): (float(en[i, k]), float(es[i, k])) for i in range(m.mobile_count) for k in range(count[i])}

    # ------------------------------------------------------------------ records
    def _require(self, flag: str, what: str) -> None:
        if not getattr(self.scene.output, flag):
            raise RuntimeError(f"{what} are recorded only when the scene sets output.{flag} = true")

    def forces(self) -> np.ndarray:
        """Force on each mobile particle by source at the last substep, (N, 4, 2) [N] (``records.FORCE_SOURCES``)."""
        self._require("forces", "forces")
        return self.records.forces.numpy().astype(np.float64)

    def take_force_sums(self) -> np.ndarray:
        """Forces summed over the substeps since the last take, (N, 4, 2) [N], then reset."""
        self._require("forces", "forces")
        return self.records.take_force_sums()

    def take_contact_stress_sums(self) -> np.ndarray:
        """Each particle's Love-Weber share of the particle-contact stress since the last take, (N, 3) [N m].

        Per particle-particle contact f (x) l (f on i from j, l = x_j - x_i),
        half to each particle; divide a layer's sum by (substeps L dy d) for Pa.
        """
        self._require("forces", "contact stresses")
        return self.records.take_contact_stress_sums()

    def _interval(self, name: str, take):
        if name not in self._interval_cache:
            self._interval_cache[name] = take()
        return self._interval_cache[name]

    def interval_force_sums(self) -> np.ndarray:
        """Force sums of the current output interval (the same for every writer of an output step)."""
        self._require("forces", "forces")
        return self._interval("forces", self.records.take_force_sums)

    def interval_contact_stress_sums(self) -> np.ndarray:
        """Contact-stress sums of the current output interval."""
        self._require("forces", "contact stresses")
        return self._interval("stress", self.records.take_contact_stress_sums)

    def interval_collision_events(self) -> np.ndarray:
        """Collision events of the current output interval (``records.COLLISION_DTYPE``)."""
        self._require("collisions", "collision events")
        if "events" not in self._interval_cache:
            self._interval_cache["events"] = np.concatenate(self._events) if self._events else np.zeros(0, dtype=COLLISION_DTYPE)
            self._events = []
        return self._interval_cache["events"]

    def take_collision_events(self) -> np.ndarray:
        """Collision events since the last take, then cleared (fields: ``records.COLLISION_DTYPE``)."""
        self._require("collisions", "collision events")
        events = np.concatenate(self._events) if self._events else np.zeros(0, dtype=COLLISION_DTYPE)
        self._events = []
        return events

    def _end_interval(self) -> None:
        """After the writers of an output step: the interval records restart."""
        if self.scene.output.forces:
            if "forces" not in self._interval_cache:
                self.records.force_sums.zero_()
            if "stress" not in self._interval_cache:
                self.records.contact_stress_sums.zero_()
        if "events" not in self._interval_cache:
            self._events = []
        self._interval_cache.clear()
        self.interval_start = self.step

    # ------------------------------------------------------------------ snapshots
    def snapshot(self) -> dict:
        """The current state, history and fluid profile as float64 numpy arrays."""
        st = self.state
        snap = {
            "step": self.step,
            "positions": st.positions.numpy().astype(np.float64),
            "velocities": st.velocities.numpy().astype(np.float64),
            "spins": st.spins.numpy().astype(np.float64),
            "history": self.model.rows(st.history.numpy(), self.model.slot_capacity).copy(),
            "contact_count": st.contact_count.numpy(),
        }
        if self.fluid is not None and self.fluid.velocity is not None:
            snap["fluid_velocity"] = self.fluid.velocity.copy()
        return snap

    def restore(self, snapshot: dict, keep_step: bool = False) -> None:
        """Continue from a :meth:`snapshot` of a simulation of the same particles.

        The precision, time step or fluid settings may differ (the accuracy
        ladder branches from one spun-up state); a fluid profile on another
        layer grid is interpolated onto this one and solved again first.
        """
        m = self.model
        st = self.state
        if snapshot["positions"].shape[0] != m.total_count:
            raise ValueError(f"snapshot has {snapshot['positions'].shape[0]} particles, this simulation {m.total_count}")
        st.positions.assign(snapshot["positions"].astype(m.np_scalar))
        st.velocities.assign(snapshot["velocities"].astype(m.np_scalar))
        st.spins.assign(snapshot["spins"].astype(m.np_scalar))
        slots = min(snapshot["history"].shape[1], m.slot_capacity)
        target = np.zeros((m.mobile_count, m.slot_capacity), dtype=st.history.numpy().dtype)
        for name in ("partner", "spring_n", "spring_s"):
            target[name][:, :slots] = snapshot["history"][name][:, :slots]
        st.history.assign(wp.array(m.flat(target), dtype=m.slot_type, device=m.device))
        st.contact_count.assign(np.minimum(snapshot["contact_count"], slots).astype(np.int32))
        if not keep_step:
            self.step = 0
        self._rebuild_due = True
        if self.fluid is not None and "fluid_velocity" in snapshot:
            old = snapshot["fluid_velocity"]
            y_old = self.scene.bed_top + (np.arange(old.size) + 0.5) * (self.scene.fluid.depth / old.size)
            self.fluid.set_velocity(np.interp(self.fluid.grid.cell_centres(), y_old, old), solved=False)

    def plan(self, steps: int) -> None:
        """Announce that the coming ``run()`` goes ``steps`` substeps: a checkpoint taken before it (at
        ``attach``) then records where the run is going, for ``warpflow resume``."""
        self.target_step = self.step + int(steps)

    # ------------------------------------------------------------------ writers
    def attach(self, writer) -> None:
        """Attach a writer (``warpflow.writers.Writer``): opens it on this run's view."""
        writer.open(self.view)
        self.writers.append(writer)
        self.stepper.invalidate()
        if not self._interval_restored:  # a run continued from a checkpoint keeps its open interval
            self._end_interval()
        if self.step == 0 and hasattr(writer, "checkpoint_due"):
            self._checkpoint(final=True)  # a run killed before its first checkpoint can start again from here

    def close(self) -> None:
        """Close every writer."""
        for w in self.writers:
            w.close()

    def _initial_outputs(self) -> None:
        """At step 0, every writer that has not written yet takes the initial state (t = 0) first."""
        fresh = [w for w in self.writers if w.every_steps and self.step == 0 and id(w) not in self._initial_written]
        if not fresh:
            return
        for w in fresh:
            self._initial_written.add(id(w))
            w.write(self.view)
        self._end_interval()

    @property
    def torn(self) -> bool:
        """Whether the last run() was stopped mid-chunk (a second Ctrl-C or SIGTERM): it refuses to go on."""
        return self._interrupts.torn

    def _stop_if_interrupted(self) -> None:
        """At a chunk's end: raise a held Ctrl-C or SIGTERM after a checkpoint of the (whole) state."""
        if self._interrupts.pending:
            self._checkpoint(final=True)
            self._interrupts.check()

    def _checkpoint(self, final: bool) -> None:
        """Hand the full state to every writer that keeps checkpoints and wants one now (or at the end)."""
        keepers = [w for w in self.writers if hasattr(w, "checkpoint_due") and (final or w.checkpoint_due(self.view))]
        if not keepers:
            return
        from warpflow import checkpoint

        arrays, attrs = checkpoint.capture(self)
        for w in keepers:
            w.write_checkpoint(self.view, arrays, attrs)

    @classmethod
    def from_checkpoint(cls, store, device: str | None = None) -> "Simulation":
        """The simulation of a store's scene, at the store's latest checkpoint (same kind of device).

        Attach ``ZarrWriter(store, resume=True)`` to continue writing the same store.
        """
        import zarr

        from warpflow import checkpoint
        from warpflow.store.checkpoints import read_checkpoint

        root = zarr.open_group(str(store), mode="r")
        scene = Scene.from_toml(root.attrs["scene_toml"], as_file=False)
        arrays, attrs = read_checkpoint(root)
        sim = cls(scene, device=device or root.attrs.get("device"))
        checkpoint.apply(sim, arrays, attrs)
        sim.planned_end_step = max(sim.planned_end_step, int(root.attrs.get("planned_end_step", 0)))
        return sim

    # ------------------------------------------------------------------ neighbour list
    def rebuild(self) -> None:
        """Rebuild the Verlet candidate lists from the current positions."""
        if self.model.mobile_count == 0:
            self._rebuild_due = False
            return
        t0 = time.perf_counter()
        if self.neighbours.rebuild(self.state.positions):
            self.stepper.invalidate()
            self.counters["candidate_regrowths"] = self.neighbours.regrowths
        self.counters["rebuilds"] += 1
        self._rebuild_due = False
        self.timings["rebuild"] += time.perf_counter() - t0

    # ------------------------------------------------------------------ chunks
    def _chunk_length(self) -> int:
        """Substeps of the next chunk: at most numerics.chunk_steps, ending on the next
        fluid update or writer output (multiples of their intervals of the absolute
        substep count), so that a run that stopped anywhere stays aligned."""
        intervals = [w.every_steps for w in self.writers if w.every_steps]
        if self.fluid is not None:
            intervals.append(self.scene.fluid.update_interval)
        limit = self.scene.numerics.chunk_steps
        g = 0
        for v in intervals:
            g = math.gcd(g, int(v))
        if g == 0:
            return limit
        # the largest divisor of the intervals' gcd within the limit: chunks then tile the run
        best = max(k for k in range(1, min(limit, g) + 1) if g % k == 0)
        to_boundary = g - self.step % g  # after an unaligned stop, first run up to the boundary
        return min(best, to_boundary) if to_boundary % best else best

    def _run_chunk(self, count: int) -> np.ndarray:
        """``count`` substeps; returns the flags.

        Collision events: the buffer grows ahead of need (to 6x a chunk's events once a chunk fills a
        quarter of it), and a chunk that may overflow it (the last one filled an eighth) runs from a
        copy of its first state, so that an overflow grows the buffer and replays the chunk.  An
        overflow without that copy (a burst of more than 8x) stops the run with ``RunStatus.OVERFLOW``.
        """
        parity = 0 if self.state is self._buffers[0] else 1
        backed_up = self._replay is not None and self.records.at_risk(self._events_pending)
        if backed_up:
            for name in ("positions", "velocities", "spins", "history", "contact_count", "impulse"):
                wp.copy(getattr(self._replay, name), getattr(self.state, name))
            images = wp.clone(self.records.images)
        while True:
            self.records.begin_chunk(self.step)
            self.stepper.run(self._buffers, parity, count)
            flags, pending = self.records.read_chunk()
            self._events_pending = pending
            if pending <= self.records.event_capacity or not backed_up:
                break
            # overflow: more events than the buffer holds; grow it and run the chunk again
            self.records.grow_events(pending)
            self.records.reset_flags()
            self.stepper.invalidate()
            self.counters["event_regrowths"] += 1
            for name in ("positions", "velocities", "spins", "history", "contact_count", "impulse"):
                wp.copy(getattr(self.state, name), getattr(self._replay, name))
            wp.copy(self.records.images, images)
        if count % 2 == 1:
            self.state = self._buffers[1 - parity]
        return flags

    def _take_events(self) -> tuple[RunStatus, str] | None:
        """Move the chunk's collision events to the interval; grow the buffer ahead of need; report an overflow."""
        pending = self._events_pending
        if pending > self.records.event_capacity:
            return RunStatus.OVERFLOW, self.records.overflow_message(self.step, pending, self.scene.numerics.chunk_steps)
        if pending:
            self._events.append(self.records.take_events(self.model.dt, count=pending))
        if self.records.grow_ahead(pending):
            self.stepper.invalidate()
            self.counters["event_regrowths"] += 1
        return None

    def _fluid_update(self) -> None:
        t0 = time.perf_counter()
        profile = self.fluid.update(self.state, self.time)
        self.counters["fluid_solves"] += 1
        self.counters["fluid_iterations"] += profile.iterations
        self.timings["fluid"] += time.perf_counter() - t0

    # ------------------------------------------------------------------ run
    def run(self, duration: float | None = None, steps: int | None = None, progress: bool = False, raise_on_failure: bool = True) -> RunResult:
        """Advance by ``duration`` seconds or ``steps`` substeps (the chunk order: module docstring).

        On instability, an overflow that cannot be grown, or a fluid solve that
        does not converge, the run stops at that chunk with a message naming
        the step, the particle and the likely cause; writers keep what they wrote.

        Args:
            duration: simulated seconds to run (rounded to whole substeps).
            steps: substeps to run (instead of duration).
            progress: show the progress of simulated time (a :class:`~warpflow.writers.ProgressBar`).
            raise_on_failure: raise :class:`SimulationError` when the run stops early.
        """
        m = self.model
        if self._interrupts.torn:
            raise RuntimeError(f"this Simulation {TORN_MESSAGE}")
        if (duration is None) == (steps is None):
            raise ValueError("run() takes exactly one of duration [s] or steps")
        if steps is None:
            if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration >= 0):
                raise ValueError(f"duration = {duration!r}: must be a finite number of seconds >= 0")
            steps = int(round(duration / m.dt))
        if not isinstance(steps, (int, np.integer)) or isinstance(steps, bool) or steps < 0:
            raise ValueError(f"steps = {steps!r}: must be an integer >= 0")
        self._interval_restored = False
        counters0, timings0 = dict(self.counters), dict(self.timings)
        t_start = time.perf_counter()
        status, message = RunStatus.FINISHED, f"ran {steps} substeps"
        first = self.step
        self.target_step = target = self.step + steps
        bar = None
        if progress:
            bar = ProgressBar()
            bar.open(self.view)
        try:
            with between_chunks() as self._interrupts:
                if self.fluid is not None and self.step == 0 and not self.fluid.solved:
                    self._fluid_update()
                self._initial_outputs()
                while self.step < target:
                    k = min(self._chunk_length(), target - self.step)
                    if m.mobile_count == 0:
                        self.step += k  # fluid alone: jump to the next event
                    else:
                        if self._rebuild_due:
                            self.rebuild()
                        t0 = time.perf_counter()
                        flags = self._run_chunk(k)
                        self.step += k
                        self.timings["dem"] += time.perf_counter() - t0
                        if flags[FLAG_UNSTABLE] or flags[FLAG_SLOTS] or flags[FLAG_STALE]:
                            status, message = diagnosis.diagnose(self, flags, k)
                            break
                        if self.scene.output.collisions:
                            stop = self._take_events()
                            if stop is not None:
                                status, message = stop
                                break
                        if flags[FLAG_REBUILD]:
                            self._rebuild_due = True
                            self.records.clear_rebuild_flag(flags)
                    if self.fluid is not None and self.step % self.scene.fluid.update_interval == 0:
                        self._fluid_update()
                    t0 = time.perf_counter()
                    if write_due(self.writers, self.step, self.view):
                        self._end_interval()
                    self._checkpoint(final=False)
                    self.timings["output"] += time.perf_counter() - t0
                    if bar is not None:
                        bar.write(self.view)
                    self._stop_if_interrupted()  # a Ctrl-C or SIGTERM of this chunk: raised now, with the chunk whole
                if status is RunStatus.FINISHED:
                    self._stop_if_interrupted()
        except diagnosis.RECOVERABLE as error:
            status, message = diagnosis.from_exception(self, error)
        finally:
            if bar is not None:
                bar.close()
            for w in self.writers:
                w.flush()
        if status is RunStatus.FINISHED:
            self._checkpoint(final=True)
        result = RunResult(
            status=status,
            message=message,
            steps=self.step - first,
            simulated_time=self.time,
            wall_time=time.perf_counter() - t_start,
            rebuilds=self.counters["rebuilds"] - counters0["rebuilds"],
            candidate_regrowths=self.counters["candidate_regrowths"] - counters0["candidate_regrowths"],
            event_regrowths=self.counters["event_regrowths"] - counters0["event_regrowths"],
            fluid_solves=self.counters["fluid_solves"] - counters0["fluid_solves"],
            fluid_iterations=self.counters["fluid_iterations"] - counters0["fluid_iterations"],
            timings={k: self.timings[k] - timings0[k] for k in self.timings},
            outputs=tuple(getattr(w, "path", None) for w in self.writers),
        )
        if status is not RunStatus.FINISHED and raise_on_failure:
            raise SimulationError(message, result)
        return result
