"""Checkpoints inside a run store, written so that a kill at any instant leaves the last one readable.

Two slots, ``checkpoint/a`` and ``checkpoint/b``, are written in turn; the
root attribute ``checkpoint`` names the complete one and is rewritten only
after every array of the new slot is on disk (zarr's local store writes each
object through a temporary file and a rename).  A slot holds the arrays and
attributes of :func:`warpflow.checkpoint.capture` plus what the writer needs
to continue the store: the outputs and collision events written up to it.
"""

from __future__ import annotations

import json

import numpy as np
import zarr
from zarr.core.sync import sync

__all__ = ["write_checkpoint", "read_checkpoint", "latest_checkpoint"]

#: the group of the two slots
CHECKPOINT_GROUP = "checkpoint"
_SLOTS = ("a", "b")


def _structured_to_columns(name: str, array: np.ndarray) -> dict[str, np.ndarray]:
    if array.dtype.names is None:
        return {name: array}
    return {f"{name}.{field}": np.ascontiguousarray(array[field]) for field in array.dtype.names}


def write_checkpoint(root: zarr.Group, arrays: dict[str, np.ndarray], attrs: dict) -> str:
    """Write a checkpoint into the free slot of the store ``root``; returns the slot's path."""
    current = root.attrs.get("checkpoint")
    slot = _SLOTS[1] if current == f"checkpoint/{_SLOTS[0]}" else _SLOTS[0]
    path = f"checkpoint/{slot}"
    # the whole prefix, zarr nodes or not: a run killed while it wrote this slot may have left folders there
    # that are no nodes yet (``path in root`` does not see them, and they would be read as the new slot's)
    sync(root.store.delete_dir("/".join(p for p in (root.path, path) if p)))
    group = root.require_group(path)
    columns: dict[str, np.ndarray] = {}
    layout: dict[str, list] = {}
    for name, array in arrays.items():
        array = np.asarray(array)
        if array.dtype.names is not None:
            layout[name] = [[f, str(array.dtype[f])] for f in array.dtype.names]
        columns.update(_structured_to_columns(name, array))
    for name, array in columns.items():
        shape = array.shape if array.size else (0,) + array.shape[1:]
        stored = group.create_array(name, shape=shape, chunks=tuple(max(s, 1) for s in shape) or (1,), dtype=array.dtype,
                                    fill_value=0, dimension_names=[f"{name}_{i}" for i in range(len(shape))])  # for xarray
        if array.size:
            stored[...] = array
    group.attrs.update({"state": json.loads(json.dumps(attrs)), "structured": layout})
    root.attrs["checkpoint"] = path  # last: the pointer moves only to a complete slot
    return path


def latest_checkpoint(root: zarr.Group) -> str | None:
    """The path of the complete checkpoint of ``root``, or None."""
    path = root.attrs.get("checkpoint")
    return path if path and path in root else None


def read_checkpoint(root: zarr.Group) -> tuple[dict[str, np.ndarray], dict]:
    """(arrays, attributes) of the latest checkpoint of ``root``.

    Raises:
        FileNotFoundError: the store holds no checkpoint.
    """
    path = latest_checkpoint(root)
    if path is None:
        raise FileNotFoundError("the store holds no checkpoint (it was written before checkpoints existed, or "
                                "killed before its first one)")
    group = root[path]
    structured = group.attrs.get("structured", {})
    arrays: dict[str, np.ndarray] = {}
    names = [name for name, _ in group.arrays()]
    for name in names:
        if "." in name and name.split(".", 1)[0] in structured:
            continue
        arrays[name] = np.asarray(group[name][...])
    for name, fields in structured.items():
        count = group[f"{name}.{fields[0][0]}"].shape[0]
        out = np.zeros(count, dtype=[(f, np.dtype(t)) for f, t in fields])
        for f, _ in fields:
            out[f] = group[f"{name}.{f}"][...]
        arrays[name] = out
    return arrays, dict(group.attrs["state"])
