"""Two-way coupling of the DEM with the layer-averaged fluid.

Every ``fluid.update_interval`` substeps: layer averages of the particles
(exact disc areas, eqs 13-14, a Warp kernel) -> particle heights and
velocities to the host -> Newton solve of eqs (9), (11), (12) with the drag
reaction inside the residual -> U(y) and C(y) uploaded to the arrays the
substep kernel interpolates (eq 10).  The drag on a particle uses U
interpolated to its centre; its reaction goes back to the same two nodes with
the same weights, so momentum is exchanged exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from warpflow.fluid import FluidParams, LayerAverager, solve_fluid
from warpflow.fluid.device_grains import grain_device
from warpflow.fluid.fluctuations import TurbulentFluctuations
from warpflow.fluid.layers import velocity_scale_of

__all__ = ["FluidCoupler", "FluidProfile", "PendingUpdate", "fluid_params", "fluid_struct"]


def fluid_params(scene) -> FluidParams:
    """The :class:`FluidParams` of a scene with a fluid."""
    return FluidParams.from_scene(scene)


@dataclass(frozen=True)
class FluidProfile:
    """The fluid and particle layer profiles of the last fluid update.

    Attributes:
        time: simulated time of the update [s].
        y: layer centres (M,) [m]; y_face: layer faces (M+1,) [m].
        U: fluid velocity (M,) [m/s].
        C: concentration (M,) [-] (eq 14); nu_g: number density (M,) [1/m^3] (eq 13).
        u_p, v_p: area-weighted mean particle velocity (M,) [m/s].
        tau_f: fluid shear stress at faces (M+1,) [Pa] (eq 11).
        tau_p: drag-integral stress at faces (M+1,) [Pa] (eq 16).
        iterations: Newton iterations of this update.
        residual_history: Newton residual norms.
    """

    time: float
    y: np.ndarray
    y_face: np.ndarray
    U: np.ndarray
    C: np.ndarray
    nu_g: np.ndarray
    u_p: np.ndarray
    v_p: np.ndarray
    tau_f: np.ndarray
    tau_p: np.ndarray
    iterations: int
    residual_history: tuple


@dataclass
class PendingUpdate:
    """A fluid update between :meth:`FluidCoupler.prepare` and :meth:`FluidCoupler.finish`.

    Attributes:
        time: simulated time of the update [s].
        y, u, v: the mobile grains' heights and the velocities the solve uses
            (u - u', v - v' with turbulent fluctuations) [m], [m/s].
        velocity_scale: the layer averager's fixed-point scale [m/s].
        transfer, layers_time: host seconds spent so far reading the grains and averaging [s].
        layers: the :class:`~warpflow.fluid.layers.LayerAverages`, once :meth:`FluidCoupler.problem` collected them.
    """

    time: float
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    velocity_scale: float
    transfer: float = 0.0
    layers_time: float = 0.0
    layers: object = None


class FluidCoupler:
    """The fluid side of a run: layer averages -> Newton solve -> U(y) on the device.

    Owns the device arrays of U and C at the layer centres that the substep
    kernel interpolates (its ``Fluid`` struct, :attr:`struct`).  Reads a
    particle state; never touches the simulation.

    Args:
        model: the :class:`~warpflow.model.Model` of a scene with a fluid.
        first_particle: the global index of the scene's first grain (a batched
            ensemble's scene; 0 for one run): the kernel reads grain i's
            fluctuation at ``i - first_particle``.
        arrays: ``(velocity, concentration)``, the device arrays (M,) of U and C
            to own, e.g. an ensemble's views into arrays of all its scenes'
            layers (:class:`~warpflow.ensemble.fluid.EnsembleFluid`); None
            (default): new ones.

    Attributes:
        fluctuations: the :class:`~warpflow.fluid.fluctuations.TurbulentFluctuations`
            of a scene with ``fluid.turbulent_fluctuations``, else None.
        velocity: U at the layer centres (M,) [m/s] of the last solve, or None.
        last: the :class:`FluidProfile` of the last update, or None.
        solved: whether ``velocity`` comes from a solve on this grid.
    """

    def __init__(self, model, first_particle: int = 0, arrays=None):
        import warp as wp

        self.model = model
        self.params = fluid_params(model.scene)
        self.fluctuations = TurbulentFluctuations.from_scene(model.scene, self.params, model.mobile_count)
        self.averager = LayerAverager.from_params(self.params, device=model.device)
        self.grid = self.params.grid
        self._centres, self._faces = self.grid.cell_centres(), self.grid.face_heights()  # each profile gets copies
        self.velocity = None
        self.last: FluidProfile | None = None
        self.solved = False
        self.timings = {"layers": 0.0, "transfer": 0.0, "newton": 0.0}
        with wp.ScopedDevice(model.device):
            if arrays is None:
                arrays = (wp.zeros(model.layer_count, dtype=model.scalar), wp.zeros(model.layer_count, dtype=model.scalar))
            self.device_velocity, self.device_concentration = arrays
            for array in arrays:
                if array.shape != (model.layer_count,) or array.dtype != model.scalar or array.device != model.device:
                    raise ValueError(f"FluidCoupler.arrays: ({model.layer_count},) {model.scalar.__name__} on "
                                     f"{model.device} each, got {array.shape} {array.dtype.__name__} on {array.device}")
            self.device_fluctuation = self.device_spanwise = None
            if self.fluctuations is not None:
                self.device_fluctuation = wp.zeros(max(model.mobile_count, 1), dtype=model.vec2)
                if self.fluctuations.spanwise_values is not None:
                    self.device_spanwise = wp.zeros(max(model.mobile_count, 1), dtype=model.scalar)
        self.struct = fluid_struct(model, self.device_velocity, self.device_concentration, self.device_fluctuation,
                                   first_particle, self.device_spanwise)

    def update(self, state, time: float) -> FluidProfile:
        """Average ``state``, solve, upload U and C; returns the new profile (eqs 9-14).

        :meth:`prepare`, :meth:`problem`, ``solve_fluid``, :meth:`finish`: a
        batched ensemble runs the same pieces for all its scenes with one
        batched solve (:func:`~warpflow.fluid.batched.solve_fluid_batch`).
        """
        import time as clock

        pending = self.prepare(state, time)
        problem = self.problem(pending)
        t0 = clock.perf_counter()
        # the grains' part on the device of a CUDA run (the numbers of its scene in an ensemble there)
        solution = solve_fluid(*problem, device=grain_device(self.model.device))
        return self.finish(pending, solution, clock.perf_counter() - t0)

    def prepare(self, state, time: float, host=None) -> "PendingUpdate":
        """The first piece of :meth:`update`: the particles to the host, the turbulent fluctuations (drawn from
        the last profile and uploaded), the layer averaging launched (not waited for).

        Args:
            state: the run's state (positions, velocities; the first N rows are the mobile grains).
            time: the simulated time of the update [s].
            host: ``(positions, velocities)`` already on the host (numpy, the
                first N rows this scene's mobile grains; an ensemble reads all
                its scenes' at once), or None to read them from ``state``.
        """
        import time as clock

        import warp as wp

        model = self.model
        n = model.mobile_count
        t0 = clock.perf_counter()
        positions, velocities = state.positions, state.velocities
        if host is None:
            host = (positions.numpy(), velocities.numpy())
        if model.scalar != wp.float64:  # the averager works in float64
            positions = wp.array(host[0].astype(np.float64), dtype=wp.vec2d, device=model.device)
            velocities = wp.array(host[1].astype(np.float64), dtype=wp.vec2d, device=model.device)
        pos = host[0][:n]
        vel = host[1][:n]
        y = pos[:, 1].astype(np.float64)
        slip_u, slip_v = self.grain_velocities(time, y, vel[:, 0].astype(np.float64), vel[:, 1].astype(np.float64))
        t1 = clock.perf_counter()
        # the fixed-point scale from the speeds already on the host: no device reduction
        speed = float(np.sqrt(np.max(np.einsum("ij,ij->i", vel, vel)))) if n else 0.0
        scale = velocity_scale_of(speed) if math.isfinite(speed) else None  # non-finite: the averager reports them
        scale = self.averager.launch(positions, velocities, n, velocity_scale=scale)
        t2 = clock.perf_counter()
        return PendingUpdate(time, y, slip_u, slip_v, scale, transfer=t1 - t0, layers_time=t2 - t1)

    def grain_velocities(self, time: float, y: np.ndarray, u: np.ndarray, v: np.ndarray) -> tuple:
        """The grain velocities the solve takes, ``(u - u', v - v')``: with turbulent fluctuations, the grains due
        a draw draw from the last solve's profile (uploaded to the kernel's array), else ``(u, v)`` themselves.

        Args:
            time: the simulated time of the update [s].
            y, u, v: the mobile grains' heights and velocities (float64, the scene's own order) [m], [m/s].
        """
        if self.fluctuations is None:
            return u, v
        # draw from the last solve's profile, then solve with what the grains feel until the next update
        model = self.model
        if self.last is not None and self.fluctuations.update(int(round(time / model.dt)), time, y, self.last.U,
                                                              self.last.C):
            self.device_fluctuation.assign(self.fluctuations.values.astype(model.np_scalar))
            if self.device_spanwise is not None:
                self.device_spanwise.assign(self.fluctuations.spanwise_values.astype(model.np_scalar))
        return self.fluctuations.effective_velocities(u, v)

    def problem(self, pending: "PendingUpdate", synchronize: bool = True) -> tuple:
        """The second piece: the layer averages of :meth:`prepare`'s launch, and the arguments of ``solve_fluid``
        ``(params, y, u - u', v - v', C, warm start)`` (``synchronize=False``: the caller waited for the device)."""
        import time as clock

        if pending.layers is None:  # else collected already (an ensemble's batched averaging)
            t0 = clock.perf_counter()
            pending.layers = self.averager.collect(pending.velocity_scale, synchronize)
            pending.layers_time += clock.perf_counter() - t0
        return (self.params, pending.y, pending.u, pending.v, pending.layers.concentration, self.velocity)

    def finish(self, pending: "PendingUpdate", solution, newton_time: float = 0.0, upload: bool = True) -> FluidProfile:
        """The last piece: take the solution, upload U and C, count the time; returns the new profile.

        Args:
            pending: what :meth:`prepare` returned (after :meth:`problem`).
            solution: the :class:`~warpflow.fluid.solver.FluidSolution` of :meth:`problem`'s arguments.
            newton_time: the host seconds of the solve [s] (this scene's share of a batched one).
            upload: upload U and C to :attr:`device_velocity` and
                :attr:`device_concentration` (False: the caller did, e.g. an
                ensemble with one upload of all its scenes').
        """
        import time as clock

        model = self.model
        layers = pending.layers
        t3 = clock.perf_counter()
        self.velocity = np.array(solution.velocity)
        if upload:
            self.device_velocity.assign(self.velocity.astype(model.np_scalar))
            self.device_concentration.assign(np.asarray(layers.concentration).astype(model.np_scalar))
        t4 = clock.perf_counter()
        self.timings["transfer"] += pending.transfer + (t4 - t3)
        self.timings["layers"] += pending.layers_time
        self.timings["newton"] += newton_time
        self.last = FluidProfile(
            time=pending.time,
            y=self._centres.copy(),
            y_face=self._faces.copy(),
            U=self.velocity.copy(),
            C=np.array(layers.concentration),
            nu_g=np.array(layers.number_density),
            u_p=np.array(layers.mean_velocity_x),
            v_p=np.array(layers.mean_velocity_y),
            tau_f=np.array(solution.fluid_stress),
            tau_p=np.array(solution.particle_stress),
            iterations=solution.iterations,
            residual_history=tuple(solution.residual_history),
        )
        self.solved = True
        return self.last

    def set_velocity(self, velocity: np.ndarray, solved: bool) -> None:
        """Take U at the layer centres (a restart, or a profile interpolated from another grid)."""
        self.velocity = np.asarray(velocity, dtype=np.float64).copy()
        self.solved = bool(solved)
        self.device_velocity.assign(self.velocity.astype(self.model.np_scalar))


def fluid_struct(model, velocity=None, concentration=None, fluctuation=None, first_particle: int = 0, spanwise=None):
    """The kernel's ``Fluid`` struct; one-element placeholders for what a scene does not have (never read)."""
    import warp as wp

    with wp.ScopedDevice(model.device):
        if velocity is None:
            velocity = wp.zeros(1, dtype=model.scalar)
            concentration = wp.zeros(1, dtype=model.scalar)
        if fluctuation is None:
            fluctuation = wp.zeros(1, dtype=model.vec2)
        if spanwise is None:
            spanwise = wp.zeros(1, dtype=model.scalar)
    fluid = model.types["Fluid"]()
    fluid.velocity = velocity
    fluid.concentration = concentration
    fluid.fluctuation = fluctuation
    fluid.spanwise = spanwise
    fluid.first_particle = int(first_particle)
    return fluid
