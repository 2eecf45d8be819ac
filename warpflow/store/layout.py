"""The store layout, described once: groups, dimensions, arrays and root attributes.

The writer creates its arrays from :data:`ARRAYS` (and records a group when
:meth:`Group.present` says so), the reader takes dimensions and the advice for
a missing array from here, and ``docs/store.md`` is rendered from this module::

    python -m warpflow.store > docs/store.md
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from warpflow.records import COLLISION_DESCRIPTIONS, COLLISION_DTYPE, COLLISION_UNITS, FORCE_SOURCES

__all__ = [
    "STORE_FORMAT",
    "CONVENTIONS",
    "COMPONENTS",
    "STRESS_COMPONENTS",
    "UNITS",
    "Group",
    "Dimension",
    "ArraySpec",
    "Attribute",
    "GROUPS",
    "DIMENSIONS",
    "ARRAYS",
    "ROOT_ATTRIBUTES",
    "COMMIT_ORDER",
    "group_of",
    "array_spec",
    "fill_value",
    "zarr_dtype",
    "constant_values",
    "render_markdown",
]

STORE_FORMAT = "warpflow-store/1"
#: the root attribute ``units``: quantity -> unit (SI throughout)
UNITS = {
    "time": "s",
    "length": "m",
    "velocity": "m/s",
    "angular_velocity": "rad/s",
    "force": "N",
    "impulse": "N s",
    "stress": "Pa",
    "concentration": "1",
    "number_density": "m^-3",
    "mass": "kg",
    "density": "kg/m^3",
    "angle": "deg",
}
#: arrays along time written last at every flush, in this order (the commit marks)
COMMIT_ORDER = ("step", "time")
#: the root attribute ``Conventions``
CONVENTIONS = "CF-1.10"
#: labels of the ``component`` and ``stress`` dimensions
COMPONENTS = ("x", "y")
STRESS_COMPONENTS = ("xx", "xy", "yy")
_COLLISION_LONG_NAMES = {"step": "substep of the event", "time": "time of the collision event", "i": "particle index",
                         "j": "partner index", "kind": "collision kind", "height": "height of the collision",
                         "impulse": "normal impulse"}
#: per group, the arrays xarray shows as coordinates besides the dimensions' own (CF ``coordinates``)
_GROUP_COORDINATES = {"particles": ("index",), "profiles": ("y", "y_face"), "collisions": ("event_time",)}


@dataclass(frozen=True)
class Group:
    """A group of arrays and the scene settings that record it.

    Attributes:
        name: the group's path ("" for the root arrays).
        present: scene -> whether a run of it records the group.
        when: the condition in words.
        advice: what to set to record it (the reader's message for a missing array).
        notes: what the group holds, in markdown.
    """

    name: str
    present: Callable[[object], bool]
    when: str
    advice: str
    notes: str = ""


@dataclass(frozen=True)
class Dimension:
    """A dimension name; ``size`` None where the run fixes it."""

    name: str
    size: int | None
    meaning: str


@dataclass(frozen=True)
class ArraySpec:
    """One array: its path, dimensions, dtype, units and description.

    Attributes:
        long_name: the CF ``long_name``, a short label ("particle velocity").
        attributes: static array attributes beyond dims, units and description.
        root_attributes: root attributes copied onto the array (e.g. ``dt``).
        source: the array whose values this one repeats, row for row (``particles/time``
            repeats ``time``, ``collisions/event_time`` repeats ``collisions/time``).
        values: the fixed values of a label array (``forces/source``), None otherwise.
    """

    path: str
    dims: tuple[str, ...]
    dtype: str
    units: str
    description: str
    attributes: tuple[tuple[str, object], ...] = ()
    root_attributes: tuple[str, ...] = ()
    long_name: str = ""
    source: str | None = None
    values: tuple | None = None

    @property
    def group(self) -> str:
        return self.path.rpartition("/")[0]

    @property
    def name(self) -> str:
        return self.path.rpartition("/")[2]

    @property
    def field(self) -> str:
        """The row's key: for a collision array the :data:`~warpflow.records.COLLISION_DTYPE` field it holds."""
        return (self.source or self.path).rpartition("/")[2]

    @property
    def is_coordinate(self) -> bool:
        """Whether xarray shows the array as a coordinate (a dimension's own name or in its group's ``coordinates``)."""
        return self.dims == (self.name,) or self.name in _GROUP_COORDINATES.get(self.group, ())

    def cf_attributes(self) -> dict:
        """The array's attributes: CF ``long_name`` and ``units``, ``description``, the CF ``coordinates`` it carries."""
        attrs = {"long_name": self.long_name or self.description, "description": self.description}
        if self.dtype != "str":
            attrs["units"] = self.units
        if self.name == "time":
            attrs.update(standard_name="time", axis="T")
        coords = [c for c in _GROUP_COORDINATES.get(self.group, ()) if c != self.name and set(_DIMS_OF[f"{self.group}/{c}".lstrip("/")]) <= set(self.dims)]
        if coords and not self.is_coordinate:
            attrs["coordinates"] = " ".join(coords)
        return attrs

    @property
    def axis(self) -> str | None:
        """``"time"`` or ``"event"`` for an array that grows along the run, else None."""
        return self.dims[0] if self.dims and self.dims[0] in ("time", "event") else None


@dataclass(frozen=True)
class Attribute:
    """A root attribute."""

    name: str
    units: str
    description: str
    when: str = "always"


def _records_particles(scene) -> bool:
    return scene.output.particles != "none"


GROUPS = (
    Group("", lambda scene: True, "always", "always written",
          "`time` and `step` are the commit marks: they are written last at every flush."),
    Group("particles", _records_particles, "`output.particles` is not `\"none\"`",
          "set output.particles to 'all' or a list of indices",
          "All mobile particles (`particles = \"all\"`) or a subset (a list of indices); `particles/index` "
          "maps the particle axis to simulation indices. `forces/*` use the same subset."),
    Group("forces", lambda scene: bool(scene.output.forces) and _records_particles(scene),
          "`output.forces = true` (and particles recorded)", "set output.forces = true",
          f"Sources, in order: {', '.join(FORCE_SOURCES)} (the terms of eqs (5)-(6)). `interval_sum` is the "
          "*sum of the forces over the substeps* since the previous output, not an impulse: multiply by `dt` "
          "(an attribute of the array and of the root) for the impulse [N s]; summed over all outputs and "
          "sources it is m (v_end - v_start); `interval_steps` says how many substeps each sum holds."),
    Group("profiles", lambda scene: scene.fluid is not None and bool(scene.output.profiles),
          "a `[fluid]` table and `output.profiles = true`", "needs a [fluid] table and output.profiles = true",
          "From the fluid's last update (`RunView.fluid_profile`); NaN rows (iterations -1) while the fluid "
          "has not been solved. The grid is the run's (`RunView.fluid_grid()`)."),
    Group("collisions", lambda scene: bool(scene.output.collisions), "`output.collisions = true`",
          "set output.collisions = true",
          "One entry per collision event (`RunView.collision_events()`, `warpflow.records.COLLISION_DTYPE`); "
          "`kind` 0 is particle-particle, 1 particle-bed (`j` >= N is then a bed particle)."),
)

DIMENSIONS = (
    Dimension("time", None, "outputs; grows along the run, chunked `output.chunk_outputs`; coordinate `time` in every group along it"),
    Dimension("particle", None, "recorded particles P (`output.particles`); `particles/index` labels it"),
    Dimension("bed_particle", None, "bed particles B (fixed)"),
    Dimension("component", 2, "(x, y): x downstream, y bed-normal; coordinate `component` = x, y"),
    Dimension("source", len(FORCE_SOURCES), "force source; coordinate `source` = " + ", ".join(FORCE_SOURCES)),
    Dimension("stress", 3, "stress components; coordinate `stress` = " + ", ".join(STRESS_COMPONENTS)),
    Dimension("layer", None, "fluid layers M; coordinate `profiles/y` (layer centre heights)"),
    Dimension("face", None, "layer faces, M + 1; coordinate `profiles/y_face` (face heights)"),
    Dimension("event", None, "collision events; grows along the run, chunked `collision_chunk_events`; "
              "coordinate `collisions/event_time`"),
)

_PARTICLE = ("time", "particle")
_FORCE = ("time", "particle", "source", "component")
_SOURCES = (("sources", list(FORCE_SOURCES)),)


def _time_of(group: str) -> ArraySpec:
    return ArraySpec(f"{group}/time", ("time",), "float64", "s",
                     "simulated time of each output (the same values as the root `time`)", long_name="simulated time",
                     source="time")


def _labels(path: str, values, meaning: str) -> ArraySpec:
    name = path.rpartition("/")[2]
    return ArraySpec(path, (name,), "str", "", f"{meaning}: {', '.join(values)}", long_name=meaning, values=tuple(values))


_COMPONENT = "vector component (x downstream, y bed-normal)"

ARRAYS = (
    ArraySpec("time", ("time",), "float64", "s", "simulated time", long_name="simulated time"),
    ArraySpec("step", ("time",), "int64", "1", "substeps since the start", long_name="substep"),
    _labels("particles/component", COMPONENTS, _COMPONENT),
    ArraySpec("particles/index", ("particle",), "int64", "1", "simulation index of each recorded particle",
              long_name="particle index"),
    ArraySpec("particles/position", _PARTICLE + ("component",), "float64", "m", "particle centre (x, y); x in [0, L)",
              long_name="particle centre"),
    ArraySpec("particles/velocity", _PARTICLE + ("component",), "float64", "m/s", "particle velocity (u, v)",
              long_name="particle velocity"),
    ArraySpec("particles/spin", _PARTICLE, "float64", "rad/s", "particle angular velocity omega",
              long_name="particle angular velocity"),
    ArraySpec("particles/image", _PARTICLE, "int32", "1",
              "periodic images crossed along x since the start: the unwrapped x is position_x + image L",
              long_name="periodic image count"),
    ArraySpec("particles/bed_position", ("bed_particle", "component"), "float64", "m",
              "bed particle centre (x, y), fixed; bed particle b is simulation index N + b (`collisions/j` >= N)",
              long_name="bed particle centre"),
    _labels("forces/component", COMPONENTS, _COMPONENT),
    _labels("forces/source", FORCE_SOURCES, "force source"),
    _labels("forces/stress", STRESS_COMPONENTS, "stress component"),
    ArraySpec("forces/instantaneous", _FORCE, "float64", "N", "force on each particle by source at the last substep",
              _SOURCES, long_name="force by source"),
    ArraySpec("forces/interval_sum", _FORCE, "float64", "N",
              "sum of the force over the substeps since the previous output; multiply by dt for the impulse [N s]",
              _SOURCES, ("dt",), long_name="force by source summed over the substeps of the interval"),
    ArraySpec("forces/interval_steps", ("time",), "int64", "1", "substeps summed in forces/interval_sum",
              long_name="substeps in the interval"),
    ArraySpec("forces/contact_stress_sum", _PARTICLE + ("stress",), "float64", "N m",
              "each particle's Love-Weber share of the particle-contact stress, (xx, xy, yy) = sum over its "
              "particle contacts of f (x) l / 2 (f on it, l to the partner), summed over the substeps since the "
              "previous output (divide by interval_steps and the layer volume for Pa)",
              (("components", list(STRESS_COMPONENTS)),), long_name="particle-contact stress share summed over the interval"),
    ArraySpec("profiles/y", ("layer",), "float64", "m", "layer centre height", long_name="height of the layer centre"),
    ArraySpec("profiles/y_face", ("face",), "float64", "m", "layer face height", long_name="height of the layer face"),
    ArraySpec("profiles/U", ("time", "layer"), "float64", "m/s", "fluid velocity U(y), eqs (9)-(11)",
              long_name="fluid velocity"),
    ArraySpec("profiles/C", ("time", "layer"), "float64", "1", "volume concentration C, eq (14)",
              long_name="particle volume concentration"),
    ArraySpec("profiles/nu_g", ("time", "layer"), "float64", "m^-3", "particle number density nu_g, eq (13)",
              long_name="particle number density"),
    ArraySpec("profiles/u_p", ("time", "layer"), "float64", "m/s", "layer-averaged particle velocity along x",
              long_name="mean particle velocity along x"),
    ArraySpec("profiles/v_p", ("time", "layer"), "float64", "m/s", "layer-averaged particle velocity along y",
              long_name="mean particle velocity along y"),
    ArraySpec("profiles/tau_f", ("time", "face"), "float64", "Pa", "fluid shear stress tau_f, eq (11)",
              long_name="fluid shear stress"),
    ArraySpec("profiles/tau_p", ("time", "face"), "float64", "Pa",
              "drag-transmitted particle stress tau_p = int_y^h nu_g F_p dy, eqs (15)-(16)",
              long_name="drag-transmitted particle shear stress"),
    ArraySpec("profiles/iterations", ("time",), "int64", "1", "Newton iterations of the fluid solve",
              long_name="Newton iterations"),
    ArraySpec("profiles/update_time", ("time",), "float64", "s", "simulated time of the fluid update the profiles come from",
              long_name="time of the fluid update"),
) + tuple(
    ArraySpec(f"collisions/{name}", ("event",), str(COLLISION_DTYPE[name]), COLLISION_UNITS[name], COLLISION_DESCRIPTIONS[name],
              long_name=_COLLISION_LONG_NAMES[name])
    for name in COLLISION_DTYPE.names
) + (
    ArraySpec("collisions/event_time", ("event",), "float64", "s",
              "simulated time of the event (the values of `collisions/time`, under a name no inherited `time` "
              "coordinate shadows in xarray)", long_name="time of the collision event", source="collisions/time"),
    # each group's own time coordinate, written after the group's data at every flush (before the commit marks)
    _time_of("particles"),
    _time_of("forces"),
    _time_of("profiles"),
)

ROOT_ATTRIBUTES = (
    Attribute("format", "", f'`"{STORE_FORMAT}"`'),
    Attribute("Conventions", "", f'`"{CONVENTIONS}"`: CF attribute conventions (`long_name`, `units`, `coordinates`)'),
    Attribute("title", "", "`warpflow run of <scene name>`"),
    Attribute("scene_name", "", "the scene's name"),
    Attribute("scene_toml", "", "the scene as TOML (`Scene.from_toml` reads it back)"),
    Attribute("warpflow_version", "", "warpflow"),
    Attribute("warp_version", "", "NVIDIA Warp"),
    Attribute("zarr_version", "", "zarr-python"),
    Attribute("device", "", "device the run used"),
    Attribute("precision", "", "`numerics.precision`"),
    Attribute("units", "", "quantity -> unit"),
    Attribute("dt", "s", "substep"),
    Attribute("every_steps", "1", "substeps between outputs"),
    Attribute("output_interval", "s", "every_steps dt"),
    Attribute("mobile_count", "1", "mobile particles of the run (recorded or not)"),
    Attribute("bed_top", "m", "bed top y_b"),
    Attribute("force_sources", "", "the `source` dimension, in order"),
    Attribute("interval_sum_note", "", "reminder that `forces/interval_sum` is a sum of forces"),
    Attribute("surface", "m", "water surface y_b + h", "with a `[fluid]` table"),
    Attribute("planned_end_step", "1", "substep the latest `run()` call runs to (written at its first output; "
              "a resumed run continues to it)"),
    Attribute("checkpoint", "", "the complete checkpoint slot, `checkpoint/a` or `checkpoint/b` "
              "(`warpflow.store.checkpoints`)", "once a checkpoint is written"),
    Attribute("resumed_at_steps", "1", "substeps at which the run was resumed from a checkpoint", "after a resume"),
)

_GROUPS = {g.name: g for g in GROUPS}
_ARRAYS = {a.path: a for a in ARRAYS}
_DIMS_OF = {a.path: a.dims for a in ARRAYS}
_FILL = {"f": np.nan, "i": -1, "u": 0, "U": "", "T": "", "O": ""}


def group_of(path: str) -> Group | None:
    """The group of an array or group path ("forces/interval_sum" or "forces"), None if unknown."""
    if path in _GROUPS:
        return _GROUPS[path]
    spec = _ARRAYS.get(path)
    return None if spec is None else _GROUPS[spec.group]


def array_spec(path: str) -> ArraySpec | None:
    """The record of array ``path``, None if the layout has no such array."""
    return _ARRAYS.get(path)


def fill_value(dtype):
    """What an array of ``dtype`` holds where nothing was written: NaN, -1 for signed integers, 0 unsigned, "" strings."""
    return _FILL[np.dtype(dtype).kind]


def zarr_dtype(dtype: str):
    """The dtype to create an array of the layout's ``dtype`` with: ``str`` (zarr v3 variable-length UTF-8) for "str"."""
    return str if dtype == "str" else np.dtype(dtype)


def constant_values() -> dict[str, np.ndarray]:
    """The fixed values of the label arrays, by path (``forces/source`` -> particles, bed, drag, gravity)."""
    return {a.path: np.array(a.values, dtype=object) for a in ARRAYS if a.values is not None}


# --------------------------------------------------------------------------- docs/store.md

_INTRO = f"""# The run store (`{STORE_FORMAT}`)

<!-- generated by `python -m warpflow.store > docs/store.md` from warpflow/store/layout.py: edit that, not this -->

A run writes one [zarr v3](https://zarr-specs.readthedocs.io/en/latest/v3/core/) directory through
`warpflow.store.ZarrWriter`, a writer (`warpflow.writers.Writer`) attached to the simulation:

```python
from warpflow.simulation import Simulation
from warpflow.store import ZarrWriter

sim = Simulation(scene)
writer = ZarrWriter("run.zarr")   # overwrite=True replaces a warpflow store (and nothing else)
sim.attach(writer)                # calls writer.open(view): the store is created now
sim.run(duration=2.0)             # write(view) every writer.every_steps substeps, flush() at the end
writer.close()
```

Read it with `warpflow.store.open_store("run.zarr")` (a `RunStore`), analyse it with
`warpflow.analysis`, draw the paper's figures with `warpflow.figures.plot_all("run.zarr", "figures/")`,
open a group as an `xarray.Dataset` with `warpflow.open_dataset("run.zarr", "profiles")` (or
`RunStore.dataset("profiles")`), and export particle frames for ParaView or OVITO with
`warpflow export run.zarr --format vtu|gsd|xyz` (`warpflow.export`).

## Writer

| member | meaning |
| --- | --- |
| `ZarrWriter(path=None, every_steps=None, *, overwrite=False, collision_chunk_events=65536, resume=False, checkpoint_interval=None, checkpoint_wall_interval=300, background=None)` | `path` default `output.path` of the scene; `background`: full chunks on a worker thread (None: on CUDA runs) |
| `open(view)` | create the store from `view.scene` (an existing path is refused unless `overwrite` and a warpflow store, `is_store`) |
| `every_steps` | substeps between outputs: given, or `round(output.interval / dt)` (at least 1), set by `open` |
| `write(view)` | take one output (the run loop calls it when `step % every_steps == 0`) |
| `flush()` | wait for the queued full chunks, then write the partial ones in memory (end of every `run()`, also on failure) |
| `close()` | flush, then write zarr's consolidated metadata (`zarr.consolidate_metadata`); later writes raise |

## With xarray

Every group opens on its own as a dataset with its own coordinates, in xarray's conventions for zarr v3
(dimension names from zarr's `dimension_names`; CF `long_name`, `units` and `coordinates` attributes;
root attribute `Conventions`):

```python
import xarray as xr

tree = xr.open_datatree("run.zarr", engine="zarr")           # every group; consolidated metadata
profiles = xr.open_zarr("run.zarr", group="profiles")        # lazy (dask), coordinates time, y, y_face
profiles.U.isel(time=-1).plot(y="y")
forces = xr.open_zarr("run.zarr", group="forces")
forces.instantaneous.sel(source="drag", component="x")
profiles.to_netcdf("profiles.nc")
```

`warpflow.open_dataset(path, group)` and `RunStore.dataset(group)` do the same and also cut every
array to the committed outputs (a store that is still being written, or was killed, has no up-to-date
consolidated metadata: they read without it). In a datatree the root `time` coordinate is inherited by
every group; `collisions/time` (along `event`) is therefore hidden there: use `collisions/event_time`,
which holds the same values.
"""

_CHUNKS = """## Chunks, memory and interrupted runs

- Time-dimension arrays are chunked `output.chunk_outputs` outputs along time and whole along
  the other axes; collision arrays `collision_chunk_events` events (default 65536). The writer
  holds one chunk of each array in memory, so memory does not grow with the run, and writes
  whole chunks. `flush()` writes the partial chunk; it is rewritten whole, from memory, by the
  next flush or when it fills. Chunking does not change the values read back.
- A full chunk can be stored on a worker thread (`ZarrWriter(background=...)`,
  `warpflow.store.background`): copies of its rows, one worker, chunks in order, at most two
  waiting; `flush()`, a checkpoint and `close()` wait for them first. The store is the same
  either way. If a chunk fails there, the error is raised in the run's thread and nothing
  more is written, not even the partial chunk of the run's end, so the store opens at what
  was committed before. By default the worker is used for runs on CUDA, where the run's
  thread mostly waits for the device. It is not used on the CPU: on this project's 2-core CPU,
  the paper scene with forces and collisions spent 63 % less time in the output but took
  4-9 % longer (the worker's zarr work holds the GIL that the run's thread needs between
  chunks). On a GPU it has not been measured yet.
- An array grows only after its data is on disk: the chunk objects are written first (zarr's
  local store writes each object atomically, through a temporary file and a rename), then the
  array's shape in its `zarr.json`; `step` and `time` are updated last.
- A process killed at any point (SIGKILL included) therefore leaves a store that opens with
  every flushed output intact. Arrays can then differ in length by the outputs of the one
  interrupted flush; `open_store` uses the shortest length over all time-dimension arrays
  (`RunStore.output_count`, and `RunStore.read` cuts every array to it), and likewise for the
  collision arrays (`RunStore.collision_count`). A reader of the raw zarr arrays should do the
  same (`warpflow.store.committed_length`).
"""


def _dims_text(dims) -> str:
    sizes = {d.name: d.size for d in DIMENSIONS}
    return "(" + ", ".join(name if sizes.get(name) is None else f"{name}={sizes[name]}" for name in dims) + ")"


def _array_row(spec: ArraySpec) -> str:
    extra = " *(coordinate)*" if spec.is_coordinate else ""
    extra += "".join(f"; attribute `{key}`" for key, _ in spec.attributes)
    extra += "".join(f"; attribute `{key}` (as the root's)" for key in spec.root_attributes)
    return f"| `{spec.path}` | {_dims_text(spec.dims)} | {spec.dtype} | {spec.units} | {spec.description}{extra} |"


def render_markdown() -> str:
    """``docs/store.md``, rendered from the records of this module."""
    lines = [_INTRO, "## Dimensions", "", "| dimension | size | meaning |", "| --- | --- | --- |"]
    lines += [f"| `{d.name}` | {'run' if d.size is None else d.size} | {d.meaning} |" for d in DIMENSIONS]
    lines += ["", "## Arrays", "",
              "SI units throughout. Every array has zarr v3 `dimension_names` and the attributes `long_name`, "
              "`units` (not on the label arrays of dtype str) and `description`; an array with an auxiliary "
              "coordinate names it in `coordinates` (CF). Coordinates are marked *(coordinate)*. Where nothing "
              "was written an array holds NaN (floats) or -1 (integers).", ""]
    for group in GROUPS:
        title = "Root arrays" if not group.name else f"`{group.name}/`"
        lines += [f"### {title}", "", f"Present: {group.when}. {group.notes}".rstrip(), "",
                  "| array | dimensions | dtype | units | content |", "| --- | --- | --- | --- | --- |"]
        lines += [_array_row(a) for a in ARRAYS if a.group == group.name]
        lines.append("")
    lines += ["## Root attributes", "", "| attribute | units | content | present |", "| --- | --- | --- | --- |"]
    lines += [f"| `{a.name}` | {a.units} | {a.description} | {a.when} |" for a in ROOT_ATTRIBUTES]
    lines += ["", "The attribute `units` holds: " + ", ".join(f"{k} {v}" for k, v in UNITS.items()) + ".", "", _CHUNKS]
    return "\n".join(lines).rstrip() + "\n"
