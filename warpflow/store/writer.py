"""Zarr v3 output of a run: :class:`ZarrWriter`, a :class:`~warpflow.writers.Writer`.

Usage::

    writer = ZarrWriter("run.zarr")
    sim.attach(writer)        # writer.open(view): the store is created now
    sim.run(duration=2.0)     # write(view) every writer.every_steps substeps, flush() at the end
    writer.close()

The arrays and when each group is recorded are :mod:`warpflow.store.layout`'s.

Interrupted runs: an array grows only after its data is on disk.  The chunk
objects are written first (zarr's local store writes each object atomically,
via a temporary file and a rename) and the array's shape (its ``zarr.json``)
is updated after; ``step`` and ``time`` are updated last.  A store whose
process was killed therefore opens with every flushed output intact; arrays
can differ in length by the outputs of one interrupted flush, and
:func:`~warpflow.store.reader.committed_length` takes the shortest.  Full chunks
may be stored on a worker thread (``background``; :mod:`warpflow.store.background`),
in the same order and with the same guarantee.
"""

from __future__ import annotations

import importlib.metadata
import json
import shutil
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import zarr

from warpflow.records import COLLISION_DTYPE, FORCE_SOURCES
from warpflow.store.background import ChunkQueue
from warpflow.store.layout import (ARRAYS, COMMIT_ORDER, CONVENTIONS, DIMENSIONS, GROUPS, STORE_FORMAT, UNITS, ArraySpec,
                                   constant_values, fill_value, zarr_dtype)

__all__ = ["ZarrWriter", "is_store"]


# --------------------------------------------------------------------------- crash-safe growth


def _with_shape(array: zarr.Array, shape: tuple[int, ...]) -> zarr.Array:
    """The same stored array seen with another shape, without saving that shape.

    Writing through it stores chunk objects only; the array's ``zarr.json`` is
    untouched until :meth:`zarr.Array.resize`.  Relies on zarr-python 3
    internals (``Array._async_array``); :func:`_write_rows` falls back to
    resize-then-write if they change.
    """
    from zarr.core.array import Array, AsyncArray

    inner = array._async_array
    return Array(AsyncArray(metadata=inner.metadata.update_shape(shape), store_path=inner.store_path, config=inner.config))


def _write_rows(array: zarr.Array, start: int, rows: np.ndarray) -> None:
    """Store ``rows`` at ``[start, start + len(rows))`` of axis 0, growing the shape only after the data."""
    stop = start + rows.shape[0]
    if stop <= array.shape[0]:
        array[start:stop] = rows
        return
    shape = (stop,) + tuple(array.shape[1:])
    try:
        ghost = _with_shape(array, shape)
    except (AttributeError, TypeError, ImportError):  # pragma: no cover - other zarr versions
        ghost = None
    if ghost is None:  # pragma: no cover
        array.resize(shape)
        array[start:stop] = rows
        return
    ghost[start:stop] = rows
    array.resize(shape)


def is_store(path: str | Path) -> bool:
    """True when ``path`` is a directory holding a warpflow store (root ``zarr.json`` with our format).

    Only such a path may ever be replaced (``overwrite``); anything else at an
    output path is refused, never deleted.
    """
    path = Path(path)
    if path.is_symlink() or not path.is_dir():
        return False
    try:
        attrs = json.loads((path / "zarr.json").read_text()).get("attributes", {})
    except (OSError, ValueError, AttributeError):
        return False
    return isinstance(attrs, dict) and str(attrs.get("format", "")).startswith("warpflow-store/")


def _clear_path(path: Path, overwrite: bool) -> None:
    """Make room for a new store at ``path``: only a warpflow store is replaced, and only with ``overwrite``."""
    if not (path.exists() or path.is_symlink()):
        return
    if not overwrite:
        raise FileExistsError(f"{path} exists: pass overwrite=True (a warpflow store only) or choose another output.path")
    if not is_store(path):
        raise FileExistsError(f"{path} exists and is not a warpflow store: it is never replaced; choose another output.path")
    shutil.rmtree(path)


# --------------------------------------------------------------------------- buffers


@dataclass
class _Series:
    """One growing array, its chunk buffer and where its rows come from.

    ``row``: (view, particle index) -> the row of an output, or for a
    collision array the name of its field of the events.
    """

    array: zarr.Array
    buffer: np.ndarray
    row: Callable[[Any, np.ndarray], Any] | str


class _ChunkedAppender:
    """Appends rows to several arrays sharing axis 0, one whole chunk at a time.

    Attributes:
        chunk: rows per chunk.
        chunk_start: index along axis 0 of the first row of the buffered chunk.
        fill: rows buffered in the current chunk.
        persisted: rows of the current chunk already on disk (by a flush).
    """

    def __init__(self, chunk: int, start: int = 0):
        self.chunk = chunk
        self.chunk_start = start
        self.fill = 0
        self.persisted = 0

    @property
    def length(self) -> int:
        """Rows appended so far (on disk or buffered)."""
        return self.chunk_start + self.fill

    def store(self, series: list[_Series], queue: ChunkQueue | None = None) -> None:
        """Write the buffered rows of the current chunk (in the list's order: commit marks last); a full chunk
        goes to ``queue`` (copies of its rows, written off this thread) where one is given.  A partial chunk is
        written here: the caller drains the queue first (:meth:`ZarrWriter.flush`)."""
        if self.fill == self.persisted:
            return
        if queue is not None and self.fill == self.chunk:
            start, rows = self.chunk_start, [(s.array, s.buffer.copy()) for s in series]
            queue.submit(lambda: [_write_rows(array, start, block) for array, block in rows])
        else:
            for s in series:
                _write_rows(s.array, self.chunk_start, s.buffer[: self.fill])
        self.persisted = self.fill
        if self.fill == self.chunk:
            self.chunk_start += self.chunk
            self.fill = 0
            self.persisted = 0


# --------------------------------------------------------------------------- where each row comes from


def _profile(field: str):
    def row(view, index):
        profile = view.fluid_profile
        return None if profile is None else getattr(profile, field)

    return row


#: array path -> (view, recorded particle indices) -> its row at an output (None: the fill value)
ROWS: dict[str, Callable[[Any, np.ndarray], Any]] = {
    "time": lambda view, index: view.time,
    "step": lambda view, index: view.step,
    "particles/position": lambda view, index: view.positions()[index],
    "particles/velocity": lambda view, index: view.velocities()[index],
    "particles/spin": lambda view, index: view.spins()[index],
    "particles/image": lambda view, index: view.image_counts()[index],
    "forces/instantaneous": lambda view, index: view.forces()[index],
    "forces/interval_sum": lambda view, index: view.force_sums()[index],
    "forces/interval_steps": lambda view, index: view.interval_steps,
    "forces/contact_stress_sum": lambda view, index: view.contact_stress_sums()[index],
    **{f"profiles/{name}": _profile(name) for name in ("U", "C", "nu_g", "u_p", "v_p", "tau_f", "tau_p", "iterations")},
    "profiles/update_time": _profile("time"),
}
ROWS.update({spec.path: ROWS[spec.source] for spec in ARRAYS if spec.source in ROWS})  # group copies of `time`


def _version(distribution: str) -> str:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


#: wall seconds between checkpoints by default (and one at the end of every run() call)
DEFAULT_CHECKPOINT_WALL_INTERVAL = 300.0


def _interval(name: str, value) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) or not (value > 0) or value == float("inf"):
        raise ValueError(f"{name} = {value!r}: must be a finite number of seconds > 0, or None (off)")
    return float(value)


def _count(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} = {value!r}: must be an integer >= 1")
    return int(value)


# --------------------------------------------------------------------------- writer


class ZarrWriter:
    """Writes a run to a zarr v3 store (layout: :mod:`warpflow.store.layout`, ``docs/store.md``).

    Args:
        path: store directory; default ``output.path`` of the scene.
        every_steps: substeps between outputs; default ``round(output.interval / dt)``, at least 1.
        overwrite: replace an existing warpflow store at ``path`` (anything else is refused).
        collision_chunk_events: collision events per chunk.
        resume: continue the store at ``path`` from its latest checkpoint (the
            run must be ``Simulation.from_checkpoint(path)``); outputs written
            after that checkpoint are dropped and written again.
        checkpoint_interval: simulated seconds between checkpoints (None: off).
        checkpoint_wall_interval: wall seconds between checkpoints (None: off);
            a checkpoint is also written at the end of every ``run()`` call.
        background: store full chunks on a worker thread
            (:mod:`warpflow.store.background`; the same store) or in the run's
            thread; None (default): on a worker for a run on CUDA, where the
            run's thread mostly waits for the device (on this project's 2-core
            CPU the worker's zarr work contends for the GIL: the output's time
            in the run's thread fell 63 % and the wall time rose 4-9 %).

    Attributes (after :meth:`open`):
        path, every_steps, dt [s], particle_index (P,), groups (the recorded groups),
        outputs_written, collisions_written (taken, on disk or buffered).

    Raises:
        ValueError: a bad ``every_steps`` or ``collision_chunk_events``; at
            :meth:`open`: no path, or recorded particle indices outside the run.
        FileExistsError: at :meth:`open`, ``path`` exists and is not a
            replaceable store.
    """

    def __init__(self, path: str | Path | None = None, every_steps: int | None = None, *, overwrite: bool = False,
                 collision_chunk_events: int = 65536, resume: bool = False, checkpoint_interval: float | None = None,
                 checkpoint_wall_interval: float | None = DEFAULT_CHECKPOINT_WALL_INTERVAL, background: bool | None = None):
        self.path = None if path is None else Path(path)
        self._every_steps = None if every_steps is None else _count("every_steps", every_steps)
        self.every_steps = self._every_steps
        self.overwrite = bool(overwrite)
        self.resume = bool(resume)
        if self.resume and self.overwrite:
            raise ValueError("ZarrWriter: resume=True continues a store, overwrite=True replaces it; pass one")
        self.checkpoint_interval = _interval("checkpoint_interval", checkpoint_interval)
        self.checkpoint_wall_interval = _interval("checkpoint_wall_interval", checkpoint_wall_interval)
        self._last_checkpoint_step = 0
        self._last_checkpoint_wall = time.monotonic()
        self.checkpoints_written = 0
        self._planned_end_step = None
        self.collision_chunk_events = _count("collision_chunk_events", collision_chunk_events)
        self.root = None
        self.groups: frozenset[str] = frozenset()
        self.outputs_written = 0
        self.collisions_written = 0
        self._closed = False
        self.background = None if background is None else bool(background)
        self._queue: ChunkQueue | None = None

    # ------------------------------------------------------------------ open
    def open(self, view) -> None:
        """Create the store for the run ``view`` shows (called by ``sim.attach``)."""
        if self.root is not None:
            raise RuntimeError(f"{self!r} is already open: a writer records one run")
        scene = view.scene
        out = scene.output
        path = self.path if self.path is not None else out.path
        if not path:
            raise ValueError("ZarrWriter needs a path: pass path= or set output.path in the scene")
        self.dt = float(view.dt)
        self.every_steps = self._every_steps or max(1, int(round(out.interval / self.dt)))
        self.mobile_count = int(view.mobile_count)
        self.particle_index = self._recorded_particles(out.particles)
        if out.forces and out.particles == "none":
            warnings.warn("output.forces = true with output.particles = 'none': no forces are recorded", stacklevel=3)
        self.groups = frozenset(g.name for g in GROUPS if g.present(scene))
        grid = view.fluid_grid() if "profiles" in self.groups else None
        if "profiles" in self.groups and grid is None:
            raise ValueError("the scene records profiles but the run has no fluid grid")
        self.path = Path(path)
        self._last_checkpoint_step = int(view.step)
        if self.background is None:
            self.background = str(view.device).startswith("cuda")
        self._queue = ChunkQueue() if self.background else None
        if self.resume:
            self._reopen(view, out.chunk_outputs)
            return
        _clear_path(self.path, self.overwrite)
        # the root's zarr.json carries the format from its first write: a run killed at any instant leaves either
        # no store or a warpflow store (which --overwrite may replace), never a bare zarr group it must refuse
        self.root = zarr.open_group(str(self.path), mode="w", zarr_format=3, attributes=self._root_attributes(view))
        self._create_arrays(grid, out.chunk_outputs, view.bed_positions())

    def _reopen(self, view, chunk_outputs: int) -> None:
        """Continue the store at ``path`` from its latest checkpoint: outputs after it are dropped (they are written again)."""
        from warpflow.store.checkpoints import latest_checkpoint

        if not is_store(self.path):
            raise FileNotFoundError(f"{self.path}: no warpflow store to resume")
        self.root = zarr.open_group(str(self.path), mode="r+", use_consolidated=False)  # consolidated metadata may be stale
        if self.root.attrs.get("scene_toml") != view.scene.to_toml():
            raise ValueError(f"{self.path}: the store was written by another scene; resume needs the store's own scene "
                             "(Simulation.from_checkpoint reads it)")
        path = latest_checkpoint(self.root)
        if path is None:
            raise FileNotFoundError(f"{self.path}: the store holds no checkpoint to resume from")
        state = self.root[path].attrs["state"]
        if int(state["step"]) != int(view.step):
            raise ValueError(f"{self.path}: the run is at step {view.step}, the store's checkpoint at step {state['step']}; "
                             "build the run with Simulation.from_checkpoint(store)")
        outputs, events = int(state["writer"]["outputs_written"]), int(state["writer"]["collisions_written"])
        self._time = _ChunkedAppender(int(chunk_outputs))
        self._events = _ChunkedAppender(self.collision_chunk_events)
        timed, commits, self._event_series = [], {}, []
        for spec in ARRAYS:
            if spec.group not in self.groups or spec.axis is None:
                continue
            array = self.root[spec.path]
            keep = events if spec.axis == "event" else outputs
            if array.shape[0] < keep:
                raise ValueError(f"{self.path}: {spec.path} holds {array.shape[0]} rows, fewer than the checkpoint's {keep}")
            if array.shape[0] > keep:
                array.resize((keep, *array.shape[1:]))
            buffer = np.full(array.chunks, fill_value(spec.dtype), dtype=spec.dtype)
            series = _Series(array, buffer, spec.field if spec.axis == "event" else ROWS[spec.path])
            if spec.axis == "event":
                self._event_series.append(series)
            elif spec.path in COMMIT_ORDER:
                commits[spec.path] = series
            else:
                timed.append(series)
        self._series = timed + [commits[name] for name in COMMIT_ORDER]
        for appender, series, count in ((self._time, self._series, outputs), (self._events, self._event_series, events)):
            appender.chunk_start = (count // appender.chunk) * appender.chunk
            appender.fill = appender.persisted = count - appender.chunk_start
            for s in series:
                if appender.fill:
                    s.buffer[: appender.fill] = s.array[appender.chunk_start : count]
        self.outputs_written, self.collisions_written = outputs, events
        self.root.attrs["resumed_at_steps"] = list(self.root.attrs.get("resumed_at_steps", [])) + [int(view.step)]

    # ------------------------------------------------------------------ checkpoints
    def checkpoint_due(self, view) -> bool:
        """A checkpoint is due: ``checkpoint_interval`` simulated or ``checkpoint_wall_interval`` wall seconds since the last."""
        if self.root is None or self._closed:
            return False
        if self.checkpoint_interval is not None and (view.step - self._last_checkpoint_step) * view.dt >= self.checkpoint_interval:
            return True
        return self.checkpoint_wall_interval is not None and time.monotonic() - self._last_checkpoint_wall >= self.checkpoint_wall_interval

    def write_checkpoint(self, view, arrays: dict, attrs: dict) -> None:
        """Flush the outputs, then store the run's state (:mod:`warpflow.store.checkpoints`) beside them."""
        from warpflow.store.checkpoints import write_checkpoint

        if self.root is None or self._closed:
            return
        self.flush()
        attrs = dict(attrs, writer={"outputs_written": self.outputs_written, "collisions_written": self.collisions_written})
        write_checkpoint(self.root, arrays, attrs)
        self._last_checkpoint_step = int(view.step)
        self._last_checkpoint_wall = time.monotonic()
        self.checkpoints_written += 1

    def _recorded_particles(self, particles) -> np.ndarray:
        if particles == "all":
            return np.arange(self.mobile_count, dtype=np.int64)
        if particles == "none":
            return np.zeros(0, dtype=np.int64)
        index = np.asarray(particles, dtype=np.int64)
        bad = index[(index < 0) | (index >= self.mobile_count)]
        if bad.size:
            raise ValueError(f"output.particles holds index {int(bad[0])}: the simulation has {self.mobile_count} "
                             f"mobile particles (indices 0..{self.mobile_count - 1})")
        return index

    def _root_attributes(self, view) -> dict:
        scene = view.scene
        attrs = {
            "format": STORE_FORMAT,
            "Conventions": CONVENTIONS,
            "title": f"warpflow run of {scene.name}",
            "scene_name": scene.name,
            "scene_toml": scene.to_toml(),
            "warpflow_version": _version("warpflow"),
            "warp_version": _version("warp-lang"),
            "zarr_version": zarr.__version__,
            "device": str(view.device),
            "precision": scene.numerics.precision,
            "units": dict(UNITS),
            "dt": self.dt,
            "every_steps": self.every_steps,
            "output_interval": self.every_steps * self.dt,
            "mobile_count": self.mobile_count,
            "bed_top": float(scene.bed_top),
            "force_sources": list(FORCE_SOURCES),
            "interval_sum_note": "forces/interval_sum is the sum of forces over substeps; impulse = interval_sum * dt",
        }
        if scene.fluid is not None:
            attrs["surface"] = float(scene.bed_top + scene.fluid.depth)
        return attrs

    def _create(self, spec: ArraySpec, sizes: dict, chunk: int) -> tuple[zarr.Array, np.ndarray]:
        trailing = tuple(sizes[d] for d in spec.dims[1:]) if spec.axis else ()
        shape = (0, *trailing) if spec.axis else tuple(sizes[d] for d in spec.dims)
        chunks = (chunk, *trailing) if spec.axis else tuple(max(n, 1) for n in shape)
        attributes = {**spec.cf_attributes(), **dict(spec.attributes), **{key: self.root.attrs[key] for key in spec.root_attributes}}
        array = self.root.create_array(spec.path, shape=shape, chunks=chunks, dtype=zarr_dtype(spec.dtype),
                                       fill_value=fill_value(spec.dtype), attributes=attributes, dimension_names=spec.dims)
        buffer = np.full(chunks, fill_value(spec.dtype), dtype=spec.dtype) if spec.axis else None
        return array, buffer

    def _create_arrays(self, grid, chunk_outputs: int, bed=np.zeros((0, 2))) -> None:
        y, y_face = (np.zeros(0), np.zeros(0)) if grid is None else (np.asarray(g, dtype=np.float64) for g in grid)
        sizes = {d.name: d.size for d in DIMENSIONS if d.size is not None}
        sizes.update(particle=len(self.particle_index), layer=len(y), face=len(y_face), bed_particle=len(bed))
        static = {"particles/index": self.particle_index, "profiles/y": y, "profiles/y_face": y_face,
                  "particles/bed_position": np.asarray(bed, dtype=np.float64).reshape(-1, 2), **constant_values()}
        self._time = _ChunkedAppender(int(chunk_outputs))
        self._events = _ChunkedAppender(self.collision_chunk_events)
        timed, commits, self._event_series = [], {}, []
        for spec in ARRAYS:
            if spec.group not in self.groups:
                continue
            chunk = self._events.chunk if spec.axis == "event" else self._time.chunk
            array, buffer = self._create(spec, sizes, chunk)
            if spec.axis is None:
                array[:] = static[spec.path]
            elif spec.axis == "event":
                self._event_series.append(_Series(array, buffer, spec.field))
            elif spec.path in COMMIT_ORDER:
                commits[spec.path] = _Series(array, buffer, ROWS[spec.path])
            else:
                timed.append(_Series(array, buffer, ROWS[spec.path]))
        self._series = timed + [commits[name] for name in COMMIT_ORDER]

    # ------------------------------------------------------------------ writer protocol
    def write(self, view) -> None:
        """Take one output from ``view`` (the run loop calls it every ``every_steps`` substeps).

        Raises:
            RuntimeError: before :meth:`open` or after :meth:`close`.
        """
        if self._closed or self.root is None:
            raise RuntimeError(f"{self!r} is {'closed' if self._closed else 'not open: attach it to a simulation'}")
        if view.target_step != self._planned_end_step:
            # where the current run() call is going: `warpflow resume` continues to it by default
            self._planned_end_step = int(view.target_step)
            self.root.attrs["planned_end_step"] = self._planned_end_step
        row = self._time.fill
        for s in self._series:
            value = s.row(view, self.particle_index)
            s.buffer[row] = fill_value(s.buffer.dtype) if value is None else value
        self._time.fill += 1
        self.outputs_written += 1
        if "collisions" in self.groups:
            self._take_collisions(view.collision_events())
        if self._time.fill == self._time.chunk:
            self._time.store(self._series, self._queue)

    def _take_collisions(self, events: np.ndarray) -> None:
        if len(events) == 0:
            return
        if events.dtype.names != COLLISION_DTYPE.names:
            raise ValueError(f"collision events have fields {events.dtype.names}, not records.COLLISION_DTYPE's {COLLISION_DTYPE.names}")
        count, done = len(events), 0
        while done < count:
            take = min(self._events.chunk - self._events.fill, count - done)
            for s in self._event_series:
                s.buffer[self._events.fill : self._events.fill + take] = events[s.row][done : done + take]
            self._events.fill += take
            done += take
            if self._events.fill == self._events.chunk:
                self._events.store(self._event_series, self._queue)
        self.collisions_written += count

    def flush(self) -> None:
        """Write the partial chunks in memory after the full ones queued (called at the end of every ``run()``)."""
        if self._closed or self.root is None:
            return
        if self._queue is not None:
            self._queue.drain()
        self._events.store(self._event_series)
        self._time.store(self._series)

    def close(self) -> None:
        """Flush, write zarr's consolidated metadata (what ``xr.open_zarr`` reads first) and close; later writes raise."""
        if not self._closed:
            try:
                self.flush()
            finally:
                self._closed = True
                if self._queue is not None:
                    self._queue.close()
            if self.root is not None:
                with warnings.catch_warnings():  # "consolidated metadata is not part of the zarr v3 specification"
                    warnings.simplefilter("ignore", UserWarning)
                    zarr.consolidate_metadata(self.root.store)

    def __enter__(self) -> "ZarrWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        path = None if self.path is None else str(self.path)
        return f"ZarrWriter({path!r}, every_steps={self.every_steps}, outputs={self.outputs_written})"
