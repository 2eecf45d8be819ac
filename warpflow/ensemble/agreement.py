"""What the scenes of one ensemble must share, checked before anything is allocated.

The scenes of a batched ensemble run in one launch of one compiled kernel, on
one substep clock, with one chunk schedule.  So they must agree on:

- the device (unless ``Ensemble(device=...)`` overrides it for all) and the
  precision;
- every compile-time option of the substep kernel: ``contact.slip_dashpot``,
  ``contact.tensile_normal``, a fluid or none, ``fluid.drag_law``, hindrance on
  or off (``fluid.hindrance_exponent > 0``), ``fluid.above_surface``, the flat
  wall (``bed.placement = "flat"`` or not), the grains' side-wall friction on or
  off (``contact.side_wall_friction_coefficient > 0``), ``output.forces`` and
  ``output.collisions``;
- the clock and the schedule: ``numerics.time_step``, ``fluid.update_interval``,
  ``output.interval``, ``output.profiles``, ``numerics.chunk_steps``;
- the layout of the contact history: ``numerics.contact_slots``.

Everything else may differ: slope, gravity and its model, the flow depth (so
tau* and the length), the particle and bed counts and placements (other than
the flat wall), the layer count and every other fluid parameter (C_D value,
mixing length, tolerance, ...), the seed, the contact parameters, the
densities, the diameter, the skin, the output path and the recorded particles.
``numerics.cpu_threads`` and ``numerics.candidate_slots`` are taken from the
ensemble as a whole (they do not change any result).
"""

from __future__ import annotations

from typing import Callable, Sequence

__all__ = ["EnsembleMismatch", "AGREEING_FIELDS", "check_agreement", "compatible_groups"]


class EnsembleMismatch(ValueError):
    """Two scenes of an ensemble differ in a field they must share.

    Attributes:
        field: the scene field (dotted), e.g. ``"numerics.time_step"``.
        values: ``((scene index, value), (scene index, value))``, the first scene and the first that differs.
    """

    def __init__(self, field: str, first: tuple[int, str, object], other: tuple[int, str, object], why: str):
        (i, name_i, value_i), (j, name_j, value_j) = first, other
        super().__init__(
            f"the scenes of an ensemble must agree on {field} ({why}): scene {i} ({name_i!r}) has {value_i!r}, "
            f"scene {j} ({name_j!r}) has {value_j!r}; run them in separate ensembles"
        )
        self.field = field
        self.values = ((i, value_i), (j, value_j))


def _fluid(attr: str) -> Callable:
    return lambda scene: None if scene.fluid is None else getattr(scene.fluid, attr)


def _hindrance(scene):
    fl = scene.fluid
    if fl is None or fl.drag_law == "none":
        return "off"
    return f"on ({fl.hindrance_exponent})" if fl.hindrance_exponent > 0.0 else "off (0.0)"


def _side_walls(scene):
    return "on" if scene.contact.side_wall_friction > 0.0 else "off"


def _flat_wall(scene):
    return scene.bed.placement if scene.bed.placement == "flat" else f"{scene.bed.placement} (no flat wall)"


_COMPILED = "a compile-time option of the substep kernel"
_CLOCK = "one substep clock and chunk schedule for all scenes"

#: (field, value of a scene, why it must agree); compared with ``==`` except where the value is a label
AGREEING_FIELDS: tuple[tuple[str, Callable, str], ...] = (
    ("numerics.precision", lambda s: s.numerics.precision, "one set of device arrays"),
    ("contact.slip_dashpot", lambda s: s.contact.slip_dashpot, _COMPILED),
    ("numerics.contact_timing", lambda s: s.numerics.contact_timing, _COMPILED),
    ("contact.tensile_normal", lambda s: s.contact.tensile_normal, _COMPILED),
    ("fluid", lambda s: "none (dry)" if s.fluid is None else "a [fluid] table", _COMPILED),
    ("fluid.drag_law", _fluid("drag_law"), _COMPILED),
    ("fluid.hindrance_exponent", _hindrance, "hindrance on or off is " + _COMPILED),
    ("fluid.above_surface", _fluid("above_surface"), _COMPILED),
    ("fluid.turbulent_fluctuations", _fluid("turbulent_fluctuations"), _COMPILED),
    ("fluid.fluctuation_spanwise", _fluid("fluctuation_spanwise"), _COMPILED),
    ("bed.placement", _flat_wall, "the flat wall is " + _COMPILED),
    ("contact.side_wall_friction_coefficient", _side_walls, "the grains' side-wall friction on or off is " + _COMPILED),
    ("output.forces", lambda s: s.output.forces, _COMPILED),
    ("output.collisions", lambda s: s.output.collisions, _COMPILED),
    ("output.profiles", lambda s: s.output.profiles, _CLOCK),
    ("numerics.time_step", lambda s: s.numerics.time_step, _CLOCK),
    ("fluid.update_interval", _fluid("update_interval"), _CLOCK),
    ("output.interval", lambda s: s.output.interval, _CLOCK),
    ("numerics.chunk_steps", lambda s: s.numerics.chunk_steps, _CLOCK),
    ("numerics.contact_slots", lambda s: s.numerics.contact_slots, "one layout of the contact history"),
)


def _same(field: str, a, b) -> bool:
    if field == "bed.placement":  # only flat or not is compiled
        return (a == "flat") == (b == "flat")
    if field == "fluid.hindrance_exponent":
        return a.split(" ")[0] == b.split(" ")[0]
    return a == b


def check_agreement(scenes: Sequence, device: str | None = None) -> None:
    """Refuse scenes that cannot share one ensemble.

    Args:
        scenes: the validated scenes (at least one).
        device: the ensemble's device override; without it the scenes must
            also agree on ``numerics.device``.

    Raises:
        EnsembleMismatch: the first field two scenes differ in (named, with both values).
        ValueError: no scenes, or something that is not a scene.
    """
    from warpflow.scene import Scene

    scenes = list(scenes)
    if not scenes:
        raise ValueError("Ensemble: needs at least one scene")
    for k, scene in enumerate(scenes):
        if not isinstance(scene, Scene):
            raise ValueError(f"Ensemble: scene {k} is a {type(scene).__name__}, not a warpflow.scene.Scene")
    fields = list(AGREEING_FIELDS)
    if device is None:
        fields.insert(0, ("numerics.device", lambda s: s.numerics.device, "one device (or pass Ensemble(device=...))"))
    first = scenes[0]
    for field, value_of, why in fields:
        reference = value_of(first)
        for k, scene in enumerate(scenes[1:], start=1):
            value = value_of(scene)
            if not _same(field, reference, value):
                raise EnsembleMismatch(field, (0, first.name, reference), (k, scene.name, value), why)


def _key(field: str, value):
    if field == "bed.placement":
        return value == "flat"
    if field == "fluid.hindrance_exponent":
        return value.split(" ")[0]
    return value


def compatible_groups(scenes: Sequence, device: str | None = None) -> list[list[int]]:
    """The scenes' indices grouped so that each group can share one ensemble (first appearance order).

    What a caller with many scenes (a sweep worker's batch) uses to split
    them into ensembles; :func:`check_agreement` passes for every group.
    """
    fields = list(AGREEING_FIELDS)
    if device is None:
        fields.insert(0, ("numerics.device", lambda s: s.numerics.device, ""))
    groups: dict[tuple, list[int]] = {}
    for k, scene in enumerate(scenes):
        key = tuple(_key(field, value_of(scene)) for field, value_of, _ in fields)
        groups.setdefault(key, []).append(k)
    return list(groups.values())
