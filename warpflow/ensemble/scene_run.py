"""One scene of an ensemble seen as a run: what its writers' :class:`~warpflow.writers.RunView` and the tests read.

A :class:`SceneRun` has the reading side of :class:`~warpflow.simulation.Simulation`
for its scene only: the state as float64 copies in the scene's own indices
(mobile ``0 .. N-1``, bed ``N ..``), the force and stress sums of its rows,
its collision events, its fluid coupler, its interval records and writers.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from warpflow.records import COLLISION_DTYPE, RunStatus
from warpflow.writers import RunView, write_due

__all__ = ["SceneRun"]


class _MobileSlice:
    """A scene's mobile particles as a state (views of the global arrays, the scene's own indices)."""

    def __init__(self, state, part: slice):
        self.positions = state.positions[part]
        self.velocities = state.velocities[part]
        self.spins = state.spins[part]


class SceneRun:
    """One scene of an ensemble, seen as a run: what a :class:`~warpflow.writers.RunView` and the tests read.

    The same reading methods as :class:`~warpflow.simulation.Simulation`
    (state as float64 copies, force and stress sums, collision events in the
    scene's own indices, the fluid coupler), for this scene only.

    Attributes:
        index: the scene's position in the ensemble.
        scene, model: its scene and (single-scene) :class:`~warpflow.model.Model`.
        view: its :class:`~warpflow.writers.RunView` (what its writers get).
        fluid: its :class:`~warpflow.coupling.FluidCoupler`, or None.
        writers: its writers.
        status, message: where it stands (``None`` while it runs; set when it stopped early).
        step: substeps done (stops at the chunk where the scene failed).
        counters: rebuilds, fluid solves and iterations of this scene.
    """

    def __init__(self, ensemble, index: int, model, fluid):
        self._ensemble = ensemble
        self.index = index
        self.scene = model.scene
        self.model = model
        self.fluid = fluid
        self.writers: list = []
        self.view = RunView(self)
        self.status: RunStatus | None = None
        self.message = ""
        self.step = 0
        self.target_step = 0
        self.interval_start = 0
        self._events: list = []
        self._interval_cache: dict = {}
        self._initial_written: set[int] = set()
        self.counters = {"fluid_solves": 0, "fluid_iterations": 0}
        self.fluid_time = 0.0

    # ------------------------------------------------------------------ identity
    @property
    def active(self) -> bool:
        """Still advancing (not stopped by a failure)."""
        return self.status is None

    @property
    def time(self) -> float:
        return self.step * self.model.dt

    @property
    def _mobile(self) -> slice:
        return self._ensemble.model.layout.mobile_slice(self.index)

    @property
    def state(self) -> _MobileSlice:
        """This scene's mobile particles in the current state (views; own indices)."""
        return _MobileSlice(self._ensemble.state, self._mobile)

    # ------------------------------------------------------------------ state (float64 copies)
    def _host(self, array: wp.array):
        """A host copy of the whole ``array`` while the ensemble writes its outputs (read once for all scenes:
        one device round trip instead of one a scene), else None."""
        cache = self._ensemble._output_cache
        if cache is None:
            return None
        host = cache.get(id(array))
        if host is None:
            host = cache[id(array)] = array.numpy().copy()
        return host

    def _rows(self, array: wp.array) -> np.ndarray:
        part = self._mobile
        host = self._host(array)
        if host is not None:
            return host[part].astype(np.float64)
        if part.stop == part.start:
            return np.zeros((0, *array.numpy().shape[1:]), dtype=np.float64)
        return array[part].numpy().astype(np.float64)

    def image_counts(self) -> np.ndarray:
        """Periodic images crossed along x by each of this scene's mobile particles (N,) int32."""
        part = self._mobile
        host = self._host(self._ensemble.records.images)
        if host is None:
            host = self._ensemble.records.images.numpy()
        return host[part.start:part.stop].copy()

    def positions(self) -> np.ndarray:
        """Mobile particle centres (N, 2) [m]."""
        return self._rows(self._ensemble.state.positions)

    def velocities(self) -> np.ndarray:
        """Mobile particle velocities (N, 2) [m/s]."""
        return self._rows(self._ensemble.state.velocities)

    def spins(self) -> np.ndarray:
        """Mobile particle angular velocities (N,) [rad/s]."""
        return self._rows(self._ensemble.state.spins)

    def contacts(self) -> dict:
        """``{(i, j): (e_n, e_s)}`` [N] for every contact slot in use, in the scene's own indices."""
        ens = self._ensemble
        m, lay = ens.model, ens.model.layout
        count = ens.state.contact_count.numpy()[self._mobile]
        history = m.rows(ens.state.history.numpy(), m.slot_capacity)[self._mobile]
        partner = lay.to_local(self.index, history["partner"])
        en, es = history["spring_n"], history["spring_s"]
        return {(i, int(partner[i, k])): (float(en[i, k]), float(es[i, k])) for i in range(len(count)) for k in range(count[i])}

    def snapshot(self) -> dict:
        """The scene's state as :meth:`Simulation.snapshot <warpflow.simulation.Simulation.snapshot>` gives it
        (bed included, history partners in the scene's own indices)."""
        ens = self._ensemble
        m, lay = ens.model, ens.model.layout
        st = ens.state
        order = np.concatenate([lay.mobile_range(self.index), lay.bed_range(self.index)])
        history = m.rows(st.history.numpy(), m.slot_capacity)[self._mobile].copy()
        used = np.arange(m.slot_capacity)[None, :] < st.contact_count.numpy()[self._mobile][:, None]
        history["partner"] = np.where(used, lay.to_local(self.index, history["partner"]), history["partner"])
        snap = {
            "step": self.step,
            "positions": st.positions.numpy()[order].astype(np.float64),
            "velocities": st.velocities.numpy()[order].astype(np.float64),
            "spins": st.spins.numpy()[order].astype(np.float64),
            "history": history,
            "contact_count": st.contact_count.numpy()[self._mobile].copy(),
        }
        if self.fluid is not None and self.fluid.velocity is not None:
            snap["fluid_velocity"] = self.fluid.velocity.copy()
        return snap

    # ------------------------------------------------------------------ records
    def _require(self, flag: str, what: str) -> None:
        if not getattr(self.scene.output, flag):
            raise RuntimeError(f"{what} are recorded only when the scene sets output.{flag} = true")

    def _take(self, array: wp.array) -> np.ndarray:
        """The scene's rows of a sum record as float64, then zeroed."""
        part = self._mobile
        if part.stop == part.start:
            return self._rows(array)
        view = array[part]
        host = self._host(array)
        if host is not None:  # the outputs' copy of all scenes' rows: this scene's, then zeroed there too
            values = host[part].astype(np.float64)
            host[part] = 0
        else:
            values = view.numpy().astype(np.float64)
        view.zero_()
        return values

    def forces(self) -> np.ndarray:
        """Force on each mobile particle by source at the last substep, (N, 4, 2) [N]."""
        self._require("forces", "forces")
        return self._rows(self._ensemble.records.forces)

    def take_force_sums(self) -> np.ndarray:
        """Forces summed over the substeps since the last take, (N, 4, 2) [N], then reset."""
        self._require("forces", "forces")
        return self._take(self._ensemble.records.force_sums)

    def take_contact_stress_sums(self) -> np.ndarray:
        """Love-Weber contact-stress sums since the last take, (N, 3) [N m], then reset."""
        self._require("forces", "contact stresses")
        return self._take(self._ensemble.records.contact_stress_sums)

    def _interval(self, name: str, take):
        if name not in self._interval_cache:
            self._interval_cache[name] = take()
        return self._interval_cache[name]

    def interval_force_sums(self) -> np.ndarray:
        self._require("forces", "forces")
        return self._interval("forces", lambda: self._take(self._ensemble.records.force_sums))

    def interval_contact_stress_sums(self) -> np.ndarray:
        self._require("forces", "contact stresses")
        return self._interval("stress", lambda: self._take(self._ensemble.records.contact_stress_sums))

    def interval_collision_events(self) -> np.ndarray:
        self._require("collisions", "collision events")
        if "events" not in self._interval_cache:
            self._interval_cache["events"] = np.concatenate(self._events) if self._events else np.zeros(0, dtype=COLLISION_DTYPE)
            self._events = []
        return self._interval_cache["events"]

    def take_collision_events(self) -> np.ndarray:
        """Collision events since the last take (own indices), then cleared."""
        self._require("collisions", "collision events")
        events = np.concatenate(self._events) if self._events else np.zeros(0, dtype=COLLISION_DTYPE)
        self._events = []
        return events

    def _zero_rows(self, array: wp.array) -> None:
        part = self._mobile
        if part.stop > part.start:
            array[part].zero_()

    def _end_interval(self) -> None:
        """After the writers of an output step: the scene's interval records restart."""
        rec = self._ensemble.records
        if self.scene.output.forces:
            if "forces" not in self._interval_cache:
                self._zero_rows(rec.force_sums)
            if "stress" not in self._interval_cache:
                self._zero_rows(rec.contact_stress_sums)
        if "events" not in self._interval_cache:
            self._events = []
        self._interval_cache.clear()
        self.interval_start = self.step

    # ------------------------------------------------------------------ writers
    def _initial_outputs(self) -> None:
        fresh = [w for w in self.writers if w.every_steps and self.step == 0 and id(w) not in self._initial_written]
        if not fresh:
            return
        for w in fresh:
            self._initial_written.add(id(w))
            w.write(self.view)
        self._end_interval()

    def _write_outputs(self) -> None:
        if write_due(self.writers, self.step, self.view):
            self._end_interval()

    def _fail(self, status: RunStatus, message: str) -> None:
        self.status, self.message = status, message

    def __repr__(self) -> str:
        state = "running" if self.active else self.status.value
        return f"SceneRun({self.index}, {self.scene.name!r}, step={self.step}, {state})"
