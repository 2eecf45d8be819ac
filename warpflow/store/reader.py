"""Reading a run's store: :func:`open_store` gives a :class:`RunStore`.

The scene is parsed back from its TOML once, and every array is cut to the
outputs (or collision events) all of them hold (:func:`committed_length`): a
killed run leaves arrays that differ by at most one flush.  An array the run
did not record raises :class:`NotRecorded`, whose message says which output
setting records it (:mod:`warpflow.store.layout`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zarr

from warpflow.scene import Scene
from warpflow.store.checkpoints import CHECKPOINT_GROUP
from warpflow.store.layout import GROUPS, array_spec, group_of

__all__ = ["RunStore", "NotRecorded", "open_store", "open_dataset", "open_datatree", "committed_length"]


def committed_length(arrays) -> int:
    """Outputs present in every one of ``arrays`` (the shortest axis 0), 0 for none."""
    lengths = [int(a.shape[0]) for a in arrays]
    return min(lengths) if lengths else 0


class NotRecorded(KeyError):
    """The store lacks an array or group: the run did not record it.

    Attributes:
        name: the array or group asked for.
        missing: what is missing, "<store> has no array 'forces/interval_sum'".
        advice: the output setting that records it ("not recorded: set output.forces = true", ...).
    """

    def __init__(self, path, name: str):
        group = group_of(name)
        kind = "group" if group is not None and array_spec(name) is None else "array"
        self.name = name
        self.missing = f"{path} has no {kind} {name!r}"
        self.advice = "not in the store" if group is None else f"not recorded: {group.advice}"
        super().__init__(f"{self.missing}: {self.advice}")

    def __str__(self) -> str:
        return str(self.args[0])


def _axis(name: str, array) -> str | None:
    """"time" or "event" for an array that grows along the run (the layout's, else the stored dimensions)."""
    spec = array_spec(name)
    if spec is not None:
        return spec.axis
    dims = tuple(getattr(array.metadata, "dimension_names", None) or array.attrs.get("_ARRAY_DIMENSIONS") or ())
    return dims[0] if dims[:1] in (("time",), ("event",)) else None


#: the groups :meth:`RunStore.dataset` opens, in the layout's order ("" is the root)
DATASET_GROUPS = tuple(g.name for g in GROUPS)


def _netcdf_attributes(attrs: dict) -> dict:
    """Attributes netCDF can hold: a dict (the root's ``units``) becomes JSON text, a bool an int."""
    out = {}
    for key, value in attrs.items():
        if isinstance(value, dict):
            value = json.dumps(value)
        elif isinstance(value, bool):
            value = int(value)
        out[key] = value
    return out


@dataclass(frozen=True)
class RunStore:
    """A store opened for reading.

    Attributes:
        path: the store directory.
        scene: the scene, parsed back from the root attribute ``scene_toml``.
        attrs: root attributes (versions, device, dt, units, ...).
        time: output times (T,) [s].
        step: output substeps (T,).
        particle_index: simulation index of each recorded particle (P,); empty
            when no particles were recorded.
        arrays: every recorded array by its path ("particles/position", ...);
            arrays along time may hold rows beyond ``output_count``: use
            :meth:`read`.  The checkpoint slots are left out
            (:mod:`warpflow.store.checkpoints` reads them).
        output_count: T, the outputs every time-dimension array holds.
        collision_count: events every collision array holds.
    """

    path: Path
    scene: Scene
    attrs: dict
    time: np.ndarray
    step: np.ndarray
    particle_index: np.ndarray
    arrays: dict = field(repr=False)
    output_count: int = 0
    collision_count: int = 0

    def has(self, name: str) -> bool:
        """Whether the store holds array ``name``, or any array of group ``name`` ("forces")."""
        return name in self.arrays or any(path.startswith(name + "/") for path in self.arrays)

    def not_recorded(self, *names: str) -> NotRecorded | None:
        """The :class:`NotRecorded` of the first of ``names`` the store lacks, None if it holds them all."""
        for name in names:
            if not self.has(name):
                return NotRecorded(self.path, name)
        return None

    def require(self, *names: str) -> None:
        """Raise :class:`NotRecorded` for the first of ``names`` the store lacks."""
        missing = self.not_recorded(*names)
        if missing is not None:
            raise missing

    def read(self, name: str, start: int = 0, stop: int | None = None, *, particle: int | None = None) -> np.ndarray:
        """Array ``name`` as numpy, cut to the committed outputs (or events).

        Args:
            name: path in the store, e.g. "profiles/C".
            start, stop: range along the first axis (time or event), within the committed length.
            particle: only this simulation particle's column of a per-particle array.

        Raises:
            NotRecorded: the store does not hold ``name``.
            KeyError: ``particle`` was not recorded.
        """
        self.require(name)
        array = self.arrays[name]
        axis = _axis(name, array)
        if axis is None:
            return np.asarray(array[...])
        limit = self.output_count if axis == "time" else self.collision_count
        start, stop = max(0, start), limit if stop is None else min(stop, limit)
        if particle is not None:
            column = self.column(particle)
            if stop <= start:
                return np.zeros((0, *array.shape[2:]), dtype=array.dtype)
            return np.asarray(array[start:stop, column])
        if stop <= start:
            return np.zeros((0, *array.shape[1:]), dtype=array.dtype)
        return np.asarray(array[start:stop])

    @property
    def dt(self) -> float:
        """Substep [s]."""
        return float(self.attrs.get("dt", self.scene.numerics.time_step))

    @property
    def every_steps(self) -> int:
        """Substeps between outputs."""
        return int(self.attrs.get("every_steps", 1))

    @property
    def bed_top(self) -> float:
        """y_b [m]."""
        return float(self.attrs.get("bed_top", self.scene.bed_top))

    @property
    def depth(self) -> float:
        """Flow depth h [m]; NaN for a dry scene."""
        return math.nan if self.scene.fluid is None else float(self.scene.fluid.depth)

    @property
    def surface(self) -> float:
        """Water surface y_b + h [m]; NaN for a dry scene."""
        return self.bed_top + self.depth

    @property
    def mobile_count(self) -> int:
        """Mobile particles in the simulation (recorded or not)."""
        return int(self.attrs.get("mobile_count", len(self.scene.particle_positions())))

    @property
    def records_all_particles(self) -> bool:
        """Whether ``particles/*`` hold every mobile particle."""
        return len(self.particle_index) == self.mobile_count and self.mobile_count > 0

    def bed_positions(self) -> np.ndarray:
        """Bed particle centres (B, 2) [m]: ``particles/bed_position``, or rebuilt from the scene for a store without it."""
        if "particles/bed_position" in self.arrays:
            return np.asarray(self.arrays["particles/bed_position"][...], dtype=np.float64)
        return self.scene.bed_positions()

    def dataset(self, group: str = "", *, chunks=None):
        """Group ``group`` ("" the root, "particles", "forces", "profiles", "collisions") as an ``xarray.Dataset``.

        Lazy: nothing is read until asked for (``chunks={}`` for dask arrays in zarr's chunks, ``chunks=None``
        xarray's own lazy arrays).  Every array is cut to the committed outputs (or events), as :meth:`read`;
        the coordinates are the group's own (``time``, ``component``, ``source``, ``stress``, ``y``, ``y_face``,
        ``index``, ``event_time``); a store written before they were stored gets ``time`` from the root.
        Attributes: the group's arrays carry CF ``long_name`` and ``units``; the dataset carries the root's
        attributes (``Conventions``, ``scene_toml``, ...; the ``units`` table as JSON text) and ``group``.

        Raises:
            NotRecorded: the run did not record the group.
            ImportError: xarray is not installed (``pip install "warpflow[io]"``).
        """
        xr = _xarray()
        if group and not self.has(group):
            raise NotRecorded(self.path, group)
        try:
            ds = self._cut(xr.open_zarr(str(self.path), group=group or None, consolidated=False, chunks=chunks))
        except ValueError as error:  # arrays of unequal lengths (a run killed mid-flush): open them one by one
            if "conflicting sizes" not in str(error):
                raise
            names = [p.rpartition("/")[2] for p in self.arrays if p.rpartition("/")[0] == group]
            ds = xr.merge([self._cut(xr.open_zarr(str(self.path), group=group or None, consolidated=False, chunks=chunks,
                                                  drop_variables=[n for n in names if n != name]))
                           for name in names], combine_attrs="drop_conflicts")
        if "time" in ds.dims and "time" not in ds.coords:  # a store written before the groups held their time
            ds = ds.assign_coords(time=("time", self.time, {"long_name": "simulated time", "units": "s"}))
        ds.attrs = {**_netcdf_attributes(self.attrs), "group": group or "/"}
        return ds

    def _cut(self, ds):
        """``ds`` cut to the committed outputs and collision events."""
        if "time" in ds.dims:
            ds = ds.isel(time=slice(0, self.output_count))
        if "event" in ds.dims:
            ds = ds.isel(event=slice(0, self.collision_count))
        return ds

    def datatree(self, *, chunks=None):
        """Every recorded group as an ``xarray.DataTree`` of :meth:`dataset` s (checkpoints left out).

        The root's ``time`` coordinate is inherited by every group, so ``collisions/time`` is left out of the
        tree: its values are ``collisions/event_time``.
        """
        xr = _xarray()
        nodes = {"/": self.dataset("", chunks=chunks)}
        for group in DATASET_GROUPS:
            if group and self.has(group):
                ds = self.dataset(group, chunks=chunks)
                if group == "collisions" and "time" in ds.variables and "event_time" in ds.variables:
                    ds = ds.drop_vars("time")
                ds.attrs = {"group": group}
                nodes["/" + group] = ds
        return xr.DataTree.from_dict(nodes)

    def column(self, particle: int) -> int:
        """Column of simulation particle ``particle`` on the particle axis.

        Raises:
            KeyError: the particle was not recorded.
        """
        where = np.flatnonzero(self.particle_index == int(particle))
        if where.size == 0:
            raise KeyError(f"particle {particle} was not recorded (output.particles holds {self.particle_index.tolist()[:20]}...)")
        return int(where[0])


def open_store(path: str | Path | RunStore) -> RunStore:
    """Open a warpflow store for reading (a :class:`RunStore` is returned as it is).

    Raises:
        FileNotFoundError: no store at ``path``.
        ValueError: the store is not a warpflow store.
    """
    if isinstance(path, RunStore):
        return path
    path = Path(path)
    if not (path / "zarr.json").exists():
        raise FileNotFoundError(f"no zarr store at {path}")
    root = zarr.open_group(str(path), mode="r", use_consolidated=False)
    attrs = dict(root.attrs)
    if "scene_toml" not in attrs:
        raise ValueError(f"{path} is not a warpflow store (no root attribute scene_toml)")
    scene = Scene.from_toml(attrs["scene_toml"], as_file=False)
    arrays = dict(_recorded_arrays(root))
    axes = {name: _axis(name, a) for name, a in arrays.items()}
    output_count = committed_length([a for name, a in arrays.items() if axes[name] == "time"])
    collision_count = committed_length([a for name, a in arrays.items() if axes[name] == "event"])
    time = np.asarray(arrays["time"][:output_count]) if "time" in arrays else np.zeros(0)
    step = np.asarray(arrays["step"][:output_count]) if "step" in arrays else np.zeros(0, dtype=np.int64)
    index = np.asarray(arrays["particles/index"][:]) if "particles/index" in arrays else np.zeros(0, dtype=np.int64)
    return RunStore(path, scene, attrs, time, step, index, arrays, output_count, collision_count)


def _recorded_arrays(group: zarr.Group, prefix: str = ""):
    """(path, array) of every array below ``group`` but the checkpoint slots: a run killed while it wrote its free
    slot leaves a folder there that is no zarr node yet, and the complete slot is read by its own module."""
    for name, node in group.members():
        path = prefix + name
        if isinstance(node, zarr.Array):
            yield path, node
        elif path != CHECKPOINT_GROUP:
            yield from _recorded_arrays(node, path + "/")


def _xarray():
    try:
        import xarray
    except ImportError as error:  # pragma: no cover - xarray is in the io and test extras
        raise ImportError("RunStore.dataset needs xarray: pip install \"warpflow[io]\" (xarray, dask, meshio, gsd, "
                          "netCDF4)") from error
    return xarray


def open_dataset(path, group: str = "", *, chunks=None):
    """Group ``group`` of the store at ``path`` as an ``xarray.Dataset``: :meth:`RunStore.dataset`."""
    return open_store(path).dataset(group, chunks=chunks)


def open_datatree(path, *, chunks=None):
    """The store at ``path`` as an ``xarray.DataTree``: :meth:`RunStore.datatree`."""
    return open_store(path).datatree(chunks=chunks)
