"""Sweeps: many runs of one scene over axes of its fields, on dask.distributed, into one zarr hierarchy.

``warpflow.sweep(...)`` (this package is callable: it is :func:`sweep`) and
``warpflow sweep SWEEP.toml`` run a sweep file (:mod:`.spec`: a base scene,
the duration, replicas by seed, axes over dotted scene fields, grid or
zipped, and ``shields``, tau*, :mod:`.shields`); ``warpflow.open_sweep(path)``
returns its summary as an :class:`xarray.Dataset` over the sweep's
dimensions (:mod:`.hierarchy`); ``warpflow plot-sweep`` draws the paper's
Fig 5 and its companions from it (:mod:`.figures`).  ``docs/sweeps.md`` is
the guide.

Modules: ``fields`` (``section.field = value`` on a scene, ``--set``),
``shields`` (a scene at a tau*), ``spec`` (the sweep file and its points),
``hierarchy`` (the zarr hierarchy, the index, the summary, :func:`open_sweep`),
``worker`` (:func:`run_points`, what a dask worker runs), ``runner``
(:func:`sweep`), ``figures`` (:func:`plot_sweep`).

dask.distributed and xarray are the optional extra ``warpflow[sweep]``;
parsing and validating a sweep needs neither.
"""

from __future__ import annotations

import sys
import types

from warpflow.sweep.fields import apply_assignments, apply_fields, parse_assignment
from warpflow.sweep.hierarchy import SUMMARY_KEYS, SWEEP_FORMAT, SweepStore, is_sweep, open_sweep
from warpflow.sweep.runner import SweepReport, plan, summarize, sweep
from warpflow.sweep.shields import SHIELDS
from warpflow.sweep.spec import REPLICA, Axis, Point, SweepError, SweepSpec, load_sweep, preset_sweeps
from warpflow.sweep.worker import PointResult, PointTask, pinned_device, run_points

__all__ = [
    "sweep",
    "plan",
    "open_sweep",
    "plot_sweep",
    "load_sweep",
    "preset_sweeps",
    "SweepSpec",
    "SweepError",
    "SweepReport",
    "SweepStore",
    "Axis",
    "Point",
    "PointTask",
    "PointResult",
    "run_points",
    "pinned_device",
    "summarize",
    "is_sweep",
    "apply_fields",
    "apply_assignments",
    "parse_assignment",
    "SHIELDS",
    "REPLICA",
    "SUMMARY_KEYS",
    "SWEEP_FORMAT",
]


def plot_sweep(store, out_dir=None):
    """The sweep figures of a sweep's hierarchy as PNG files (:func:`warpflow.sweep.figures.plot_sweep`)."""
    from warpflow.sweep.figures import plot_sweep as plot

    return plot(store, out_dir)


class _CallableModule(types.ModuleType):
    """``warpflow.sweep(...)`` is :func:`sweep`, while ``warpflow.sweep`` stays this package."""

    def __call__(self, *args, **kwargs) -> SweepReport:
        return sweep(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
