"""A run's full state as plain arrays, so that a run continues bit-identically from it.

:func:`capture` takes everything the next substep, rebuild, fluid update and
output depend on: the particle state and contact history (raw, in the
device's slot layout), the Verlet lists and their reference positions (the
rebuild schedule), the interval records (force and stress sums, pending
collision events), the fluid profile on the device and the last profile
written, the step, the counters.  :func:`apply` puts it back into a fresh
:class:`~warpflow.simulation.Simulation` of the same scene on the same kind of
device.  Where checkpoints live: :mod:`warpflow.store.checkpoints`.
"""

from __future__ import annotations

import numpy as np
import warp as wp

__all__ = ["capture", "apply", "CHECKPOINT_FORMAT"]

CHECKPOINT_FORMAT = "warpflow-checkpoint/1"

_STATE = ("positions", "velocities", "spins", "contact_count", "impulse")
_PROFILE_ARRAYS = ("y", "y_face", "U", "C", "nu_g", "u_p", "v_p", "tau_f", "tau_p")


def _history_rows(array: wp.array) -> dict[str, np.ndarray]:
    raw = array.numpy()
    return {f"history_{name}": np.ascontiguousarray(raw[name]) for name in ("partner", "spring_n", "spring_s")}


def capture(sim) -> tuple[dict[str, np.ndarray], dict]:
    """(arrays, attributes) of the run's state at a chunk boundary."""
    m = sim.model
    st = sim.state
    arrays = {name: getattr(st, name).numpy().copy() for name in _STATE}
    arrays.update(_history_rows(st.history))
    lists = sim.neighbours
    arrays["candidates"] = lists.candidates.numpy().copy()
    arrays["candidate_count"] = lists.candidate_count.numpy().copy()
    arrays["reference_positions"] = lists.reference_positions.numpy().copy()
    rec = sim.records
    arrays["images"] = rec.images.numpy().copy()
    if sim.scene.output.forces:
        arrays["force_sums"] = rec.force_sums.numpy().copy()
        arrays["contact_stress_sums"] = rec.contact_stress_sums.numpy().copy()
    if sim.scene.output.collisions:
        pending = np.concatenate(sim._events) if sim._events else np.zeros(0, dtype=rec_dtype())
        arrays["pending_events"] = pending
    attrs = {
        "format": CHECKPOINT_FORMAT,
        "step": int(sim.step),
        "target_step": int(max(sim.target_step, sim.step)),
        "interval_start": int(sim.interval_start),
        "rebuild_due": bool(sim._rebuild_due),
        "candidate_capacity": int(lists.capacity),
        "candidate_regrowths": int(lists.regrowths),
        "event_capacity": int(rec.event_capacity),
        "events_pending": int(getattr(sim, "_events_pending", 0)),
        "counters": {k: int(v) for k, v in sim.counters.items()},
        "device_kind": "cuda" if m.device.is_cuda else "cpu",
        "precision": sim.scene.numerics.precision,
    }
    fluid = sim.fluid
    if fluid is not None:
        attrs["fluid_solved"] = bool(fluid.solved)
        attrs["fluid_has_velocity"] = fluid.velocity is not None
        if fluid.velocity is not None:
            arrays["fluid_velocity"] = np.asarray(fluid.velocity, dtype=np.float64).copy()
        arrays["fluid_device_velocity"] = fluid.device_velocity.numpy().copy()
        arrays["fluid_device_concentration"] = fluid.device_concentration.numpy().copy()
        if fluid.fluctuations is not None:
            walk_arrays, walk_attrs = fluid.fluctuations.state()
            arrays.update(walk_arrays)
            attrs.update(walk_attrs)
            arrays["fluid_device_fluctuation"] = fluid.device_fluctuation.numpy().copy()
            if fluid.device_spanwise is not None:
                arrays["fluid_device_spanwise"] = fluid.device_spanwise.numpy().copy()
        last = fluid.last
        attrs["fluid_has_last"] = last is not None
        if last is not None:
            for name in _PROFILE_ARRAYS:
                arrays[f"last_{name}"] = np.asarray(getattr(last, name)).copy()
            arrays["last_residual_history"] = np.asarray(last.residual_history, dtype=np.float64)
            attrs["last_time"] = float(last.time)
            attrs["last_iterations"] = int(last.iterations)
    return arrays, attrs


def rec_dtype():
    from warpflow.records import COLLISION_DTYPE

    return COLLISION_DTYPE


def apply(sim, arrays: dict[str, np.ndarray], attrs: dict) -> None:
    """Put a :func:`capture` back into ``sim`` (a fresh simulation of the same scene)."""
    m = sim.model
    if attrs.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"checkpoint format {attrs.get('format')!r}: this warpflow reads {CHECKPOINT_FORMAT!r}")
    kind = "cuda" if m.device.is_cuda else "cpu"
    if attrs["device_kind"] != kind:
        raise ValueError(f"checkpoint written on {attrs['device_kind']}, this run is on {kind}: resume on the same kind of device "
                         "(results are bit-identical only on the same device)")
    if arrays["positions"].shape[0] != m.total_count:
        raise ValueError(f"checkpoint has {arrays['positions'].shape[0]} particles, the scene {m.total_count}")
    sim.state = sim._buffers[0]
    st = sim.state
    for name in _STATE:
        getattr(st, name).assign(arrays[name])
    history = st.history.numpy()
    for name in ("partner", "spring_n", "spring_s"):
        history[name] = arrays[f"history_{name}"]
    st.history.assign(wp.array(history, dtype=m.slot_type, device=m.device))
    # the spare buffer holds the same bed (never written) and is overwritten for mobile particles
    lists = sim.neighbours
    if int(attrs["candidate_capacity"]) != lists.capacity:
        lists.capacity = int(attrs["candidate_capacity"])
        lists.candidates = wp.zeros(m.mobile_count * lists.capacity, dtype=wp.int32, device=m.device)
        lists.struct = lists._struct()
    lists.regrowths = int(attrs["candidate_regrowths"])
    lists.candidates.assign(arrays["candidates"])
    lists.candidate_count.assign(arrays["candidate_count"])
    lists.reference_positions.assign(arrays["reference_positions"])
    rec = sim.records
    if int(attrs["event_capacity"]) != rec.event_capacity:
        rec._allocate_events(int(attrs["event_capacity"]))
    rec.reset_flags()
    rec.event_count.zero_()
    if "images" in arrays:
        rec.images.assign(arrays["images"])
    if "force_sums" in arrays:
        rec.force_sums.assign(arrays["force_sums"])
        rec.contact_stress_sums.assign(arrays["contact_stress_sums"])
    sim._events = [np.asarray(arrays["pending_events"]).astype(rec_dtype())] if len(arrays.get("pending_events", ())) else []
    sim._interval_cache = {}
    sim._events_pending = int(attrs.get("events_pending", 0))
    sim.step = int(attrs["step"])
    sim.target_step = sim.step
    #: where the interrupted run() call was going: ``warpflow resume`` continues to it by default
    sim.planned_end_step = int(attrs.get("target_step", sim.step))
    sim.interval_start = int(attrs["interval_start"])
    sim._interval_restored = True
    sim._rebuild_due = bool(attrs["rebuild_due"])
    sim.counters.update({k: int(v) for k, v in attrs["counters"].items()})
    fluid = sim.fluid
    if fluid is not None:
        fluid.velocity = np.array(arrays["fluid_velocity"]) if attrs["fluid_has_velocity"] else None
        fluid.solved = bool(attrs["fluid_solved"])
        fluid.device_velocity.assign(arrays["fluid_device_velocity"])
        fluid.device_concentration.assign(arrays["fluid_device_concentration"])
        if fluid.fluctuations is not None:
            if "fluctuation_values" not in arrays:
                raise ValueError("checkpoint has no turbulent fluctuations, but the scene's fluid.turbulent_fluctuations "
                                 "asks for them: resume with the scene the checkpoint was written with")
            fluid.fluctuations.restore(arrays, attrs)
            fluid.device_fluctuation.assign(arrays["fluid_device_fluctuation"])
            if fluid.device_spanwise is not None:
                fluid.device_spanwise.assign(arrays["fluid_device_spanwise"])
        fluid.last = None
        if attrs["fluid_has_last"]:
            from warpflow.coupling import FluidProfile

            fluid.last = FluidProfile(
                time=float(attrs["last_time"]),
                iterations=int(attrs["last_iterations"]),
                residual_history=tuple(float(v) for v in arrays["last_residual_history"]),
                **{name: np.array(arrays[f"last_{name}"]) for name in _PROFILE_ARRAYS},
            )
    sim.stepper.invalidate()
