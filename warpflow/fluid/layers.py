"""Layer averages of the particles, eqs (13)-(14) of model.md: the launcher of :mod:`warpflow.kernels.layers`.

Exact disc areas per layer accumulated in int64 fixed point (bit-identical
for identical inputs on one device), turned into the concentration C_j
(eq 14), the number density nu_g_j (eq 13) and area-weighted particle
velocity moments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from warpflow.derived import A2, A3
from warpflow.fluid.checks import check_finite, check_int, check_positive, readonly
from warpflow.fluid.params import FluidParams
from warpflow.kernels import layers as layer_kernels

__all__ = ["FIXED_POINT_SCALE", "MIN_VELOCITY_SCALE", "velocity_scale_of", "LayerAverages", "LayerAverager",
           "BatchedLayerAverager"]

#: Fixed-point units per d^2 of disc area in the layer accumulator.
FIXED_POINT_SCALE = 2.0**40
#: Smallest velocity scale the layer averager uses [m/s] (keeps the
#: fixed-point momentum scale finite when every particle is at rest).
MIN_VELOCITY_SCALE = 2.0**-30


def velocity_scale_of(speed: float) -> float:
    """u_scale of the fixed-point momenta for a largest particle speed [m/s]: the smallest
    power of two above ``speed``, at least :data:`MIN_VELOCITY_SCALE`."""
    return MIN_VELOCITY_SCALE if speed <= MIN_VELOCITY_SCALE else 2.0 ** math.frexp(speed)[1]


@dataclass(frozen=True)
class LayerAverages:
    """Particle statistics per fluid layer (float64, shape (M,) each).

    Attributes:
        area: A_j, disc area of the particles inside layer j [m^2]
            (resolution d^2 * 2**-40 per contribution).
        concentration: C_j = A_j / (L dy) * A3 / A2 (eq 14) [-]; with a
            channel width W, the volume fraction over the width,
            A_j / (L dy) * A3 / A2 * d / W.
        number_density: nu_g_j = A_j / (L dy) / (A2 d^3) (eq 13) [1/m^3]
            (times d / W with a channel width W).
        mean_velocity_x: area-weighted mean particle u, 0 where A_j = 0 [m/s].
        mean_velocity_y: area-weighted mean particle v, 0 where A_j = 0 [m/s].
        mean_square_velocity_x: area-weighted mean u^2 [m^2/s^2].
        mean_square_velocity_y: area-weighted mean v^2 [m^2/s^2].
        velocity_scale: u_scale used for the fixed point [m/s].
    """

    area: np.ndarray
    concentration: np.ndarray
    number_density: np.ndarray
    mean_velocity_x: np.ndarray
    mean_velocity_y: np.ndarray
    mean_square_velocity_x: np.ndarray
    mean_square_velocity_y: np.ndarray
    velocity_scale: float

    @property
    def velocity_variance_x(self) -> np.ndarray:
        """Area-weighted variance of u [m^2/s^2] (clipped at 0 against rounding)."""
        return np.maximum(self.mean_square_velocity_x - self.mean_velocity_x**2, 0.0)

    @property
    def velocity_variance_y(self) -> np.ndarray:
        """Area-weighted variance of v [m^2/s^2] (clipped at 0 against rounding)."""
        return np.maximum(self.mean_square_velocity_y - self.mean_velocity_y**2, 0.0)


class LayerAverager:
    """Launcher of the layer-averaging kernel with its buffers allocated once.

    Args:
        layer_count: number of fluid layers M.
        diameter: particle diameter d [m].
        periodic_length: streamwise period L [m].
        bed_y: bed top y_b [m].
        depth: flow depth h [m].
        device: Warp device (``None``: the default device).
        width: channel width W [m] over which C and nu_g are taken (``None``,
            default: the slab one diameter thick, W = d; else >= d).
    """

    def __init__(self, layer_count: int, diameter: float, periodic_length: float, bed_y: float, depth: float,
                 device=None, width: float | None = None):
        for name, value in (("diameter", diameter), ("periodic_length", periodic_length), ("depth", depth)):
            check_positive(name, value, owner="LayerAverager")
        check_int("layer_count", layer_count, 1, owner="LayerAverager")
        check_finite("bed_y", bed_y, owner="LayerAverager")
        self.layer_count = int(layer_count)
        self.diameter = float(diameter)
        self.periodic_length = float(periodic_length)
        self.bed_y = float(bed_y)
        self.depth = float(depth)
        self.layer_height = self.depth / self.layer_count
        if width is not None:
            check_positive("width", width, owner="LayerAverager")
            if not width >= self.diameter:
                raise ValueError(f"LayerAverager.width = {width!r}: must be >= the diameter {self.diameter!r} m, or None")
        #: d / W, or None for the slab (W = d: the arithmetic of eq (14) unchanged)
        self.width_ratio = None if width is None else self.diameter / float(width)
        self.device = wp.get_device(device)
        shape = (self.layer_count, layer_kernels.MOMENT_COUNT)
        self._moments = wp.zeros(shape, dtype=wp.int64, device=self.device)
        self._speed_max = wp.zeros(1, dtype=wp.float64, device=self.device)
        pinned = self.device.is_cuda
        self._moments_host = wp.zeros(shape, dtype=wp.int64, device="cpu", pinned=pinned)
        self._speed_host = wp.zeros(1, dtype=wp.float64, device="cpu", pinned=pinned)

    @classmethod
    def from_params(cls, params: FluidParams, device=None) -> "LayerAverager":
        """An averager on the grid of ``params``."""
        return cls(params.layer_count, params.diameter, params.periodic_length, params.bed_y, params.depth, device,
                   width=params.channel_width)

    def _as_vec2d(self, name: str, values) -> wp.array:
        if isinstance(values, wp.array):
            if values.dtype != wp.vec2d:
                raise ValueError(f"{name}: dtype must be wp.vec2d, got {values.dtype}")
            if values.device != self.device:
                raise ValueError(f"{name}: on device {values.device}, the averager is on {self.device}")
            return values
        array = np.asarray(values, dtype=np.float64)
        if array.ndim != 2 or array.shape[1] != 2:
            raise ValueError(f"{name}: must have shape (N, 2), got {array.shape}")
        return wp.array(array, dtype=wp.vec2d, device=self.device)

    def max_speed(self, positions, velocities, particle_count: int) -> float:
        """Largest particle speed [m/s] (device reduction, one scalar read back).

        +inf when a position height or a velocity is not finite.
        """
        positions = self._as_vec2d("positions", positions)
        velocities = self._as_vec2d("velocities", velocities)
        if particle_count == 0:
            return 0.0
        self._speed_max.zero_()
        wp.launch(layer_kernels.max_particle_speed, dim=particle_count,
                  inputs=[positions, velocities, particle_count],
                  outputs=[self._speed_max], device=self.device)
        wp.copy(self._speed_host, self._speed_max)
        wp.synchronize_device(self.device)
        return float(self._speed_host.numpy()[0])

    def compute(self, positions, velocities, particle_count: int | None = None,
                velocity_scale: float | None = None) -> LayerAverages:
        """Layer profiles of the first ``particle_count`` particles.

        Args:
            positions: particle centres, ``wp.array(dtype=wp.vec2d)`` on the
                averager's device (a numpy (N, 2) array is copied over) [m].
                A particle with a non-finite height is skipped by the kernel
                (and reported as an error when velocity_scale is None).
            velocities: particle velocities, same layout [m/s].
            particle_count: particles to average (default: all of
                ``positions``).
            velocity_scale: u_scale of the fixed-point momenta [m/s]; ``None``
                (default) takes the smallest power of two above the largest
                speed (one scalar read back).  Pass it to avoid that sync; it
                must be >= the largest speed for the documented overflow bound.

        Returns:
            The :class:`LayerAverages`; bit-identical for identical inputs on
            one device.

        Raises:
            ValueError: bad shapes/dtypes, a count larger than the arrays,
                non-finite velocities or a bad velocity_scale.
        """
        return self.collect(self.launch(positions, velocities, particle_count, velocity_scale))

    def launch(self, positions, velocities, particle_count: int | None = None,
               velocity_scale: float | None = None) -> float:
        """The first half of :meth:`compute`: the kernel launch and the copy of the moments to the host,
        without waiting for them (the arguments and errors of :meth:`compute`).

        Returns:
            the velocity scale used; pass it to :meth:`collect`.
        """
        positions = self._as_vec2d("positions", positions)
        velocities = self._as_vec2d("velocities", velocities)
        if particle_count is None:
            particle_count = positions.shape[0]
        check_int("particle_count", particle_count, 0, owner=None)
        particle_count = int(particle_count)
        if particle_count > positions.shape[0] or particle_count > velocities.shape[0]:
            raise ValueError(f"particle_count = {particle_count} exceeds the arrays (positions {positions.shape[0]}, "
                             f"velocities {velocities.shape[0]})")
        if velocity_scale is None:
            speed = self.max_speed(positions, velocities, particle_count)
            if not math.isfinite(speed):
                raise ValueError("positions or velocities: contain non-finite values")
            velocity_scale = velocity_scale_of(speed)
        elif not (math.isfinite(velocity_scale) and velocity_scale > 0.0):
            raise ValueError(f"velocity_scale = {velocity_scale!r}: must be finite and > 0 [m/s]")
        velocity_scale = float(velocity_scale)

        self._moments.zero_()
        if particle_count > 0:
            wp.launch(
                layer_kernels.accumulate_layer_moments,
                dim=particle_count,
                inputs=[positions, velocities, particle_count, self.bed_y, self.layer_height, self.layer_count,
                        self.diameter, FIXED_POINT_SCALE, FIXED_POINT_SCALE / velocity_scale,
                        FIXED_POINT_SCALE / velocity_scale**2],
                outputs=[self._moments],
                device=self.device,
            )
        wp.copy(self._moments_host, self._moments)
        return velocity_scale

    def collect(self, velocity_scale: float, synchronize: bool = True) -> LayerAverages:
        """The second half of :meth:`compute`: the :class:`LayerAverages` of the last :meth:`launch`.

        Args:
            velocity_scale: what :meth:`launch` returned.
            synchronize: wait for the device first (default); ``False`` when
                the caller already synchronised it after launching several
                averagers (a batched ensemble: one wait for all).
        """
        if synchronize:
            wp.synchronize_device(self.device)
        moments = self._moments_host.numpy().astype(np.float64)
        fields = _layer_fields(moments, self.diameter**2 / FIXED_POINT_SCALE, self.periodic_length * self.layer_height,
                               A2 * self.diameter**3, self.width_ratio, velocity_scale, velocity_scale**2)
        return LayerAverages(*fields, velocity_scale=velocity_scale)


def _layer_fields(moments: np.ndarray, area_factor, cell_area, density_divisor, width_ratio, velocity_scale,
                  velocity_scale_sq) -> tuple:
    """The arrays of :class:`LayerAverages` (read-only, in its field order) from the float64 moments (M, 5).

    The factors are scalars (one scene) or per-layer arrays (scenes concatenated, each scene's scalars computed
    as for one scene and repeated over its layers): the arithmetic is elementwise, so each layer's values are
    the same either way.  ``area_factor`` = d^2 / 2**40, ``cell_area`` = L dy, ``density_divisor`` = A2 d^3,
    ``width_ratio`` d / W or None (an array: 1.0 where a scene has none, x * 1.0 being x).
    """
    area_units = moments[:, 0]
    occupied = area_units > 0.0
    safe = np.where(occupied, area_units, 1.0)

    def mean(column: int, scale) -> np.ndarray:
        return readonly(np.where(occupied, moments[:, column] / safe * scale, 0.0))

    area = area_units * area_factor
    area_fraction = area / cell_area
    concentration = area_fraction * (A3 / A2)
    number_density = area_fraction / density_divisor
    if width_ratio is not None:  # over the channel width W instead of the slab d
        concentration = concentration * width_ratio
        number_density = number_density * width_ratio
    return (readonly(area), readonly(concentration), readonly(number_density), mean(1, velocity_scale),
            mean(2, velocity_scale), mean(3, velocity_scale_sq), mean(4, velocity_scale_sq))


class BatchedLayerAverager:
    """The layer averages of B scenes in one launch: each scene's :class:`LayerAverager` result, bit for bit.

    The particles of all scenes lie in one pair of device arrays, scene by
    scene (scene s's are rows ``particle_offset[s] ..`` of an ensemble's
    mobile particles); each particle is averaged into its own scene's rows of
    one int64 accumulator (scene s's layers at ``layer_offset[s] ..``) with
    its scene's bed, layer height, layer count, diameter and fixed-point
    scales (:func:`~warpflow.kernels.layers.batched_layer_kernel`).  The
    integer sums do not depend on the order of the additions and
    :func:`_layer_fields` is elementwise, so each scene's
    :class:`LayerAverages` are those of its own averager on its own particles
    with the same velocity scale.  One launch, one copy of all moments to the
    host, one set of numpy operations for all scenes.

    Args:
        averagers: one :class:`LayerAverager` per scene (its grid, diameter,
            period and width; all on one device).
        particle_counts: (B,) particles of each scene, consecutive in the arrays.
    """

    def __init__(self, averagers, particle_counts):
        self.averagers = list(averagers)
        counts = np.asarray(particle_counts, dtype=np.int64)
        if len(counts) != len(self.averagers) or not self.averagers:
            raise ValueError(f"BatchedLayerAverager: {len(self.averagers)} averagers for {len(counts)} particle counts")
        if np.any(counts < 0):
            raise ValueError(f"BatchedLayerAverager.particle_counts = {counts.tolist()}: must be >= 0")
        self.device = self.averagers[0].device
        if any(a.device != self.device for a in self.averagers):
            raise ValueError("BatchedLayerAverager: the averagers must be on one device")
        self.scene_count = len(self.averagers)
        self.particle_counts = counts
        self.particle_count = int(counts.sum())
        self.particle_offset = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        self.layer_counts = np.array([a.layer_count for a in self.averagers], dtype=np.int64)
        self.layer_offset = np.concatenate([[0], np.cumsum(self.layer_counts)[:-1]]).astype(np.int64)
        self.layer_total = int(self.layer_counts.sum())
        dev = self.device
        scene_of = np.repeat(np.arange(self.scene_count, dtype=np.int32), counts)
        self._scene_of = wp.array(scene_of if len(scene_of) else np.zeros(1, np.int32), dtype=wp.int32, device=dev)
        self._first_layer = wp.array(self.layer_offset.astype(np.int32), dtype=wp.int32, device=dev)
        self._layer_count = wp.array(self.layer_counts.astype(np.int32), dtype=wp.int32, device=dev)
        geometry = [[a.bed_y, a.layer_height, a.diameter] for a in self.averagers]
        self._geometry = wp.array(np.array(geometry, dtype=np.float64), dtype=wp.float64, device=dev)
        pinned = dev.is_cuda
        self._scales = wp.zeros((self.scene_count, 2), dtype=wp.float64, device=dev)
        self._scales_host = wp.zeros((self.scene_count, 2), dtype=wp.float64, device="cpu", pinned=pinned)
        shape = (self.layer_total, layer_kernels.MOMENT_COUNT)
        self._moments = wp.zeros(shape, dtype=wp.int64, device=dev)
        self._moments_host = wp.zeros(shape, dtype=wp.int64, device="cpu", pinned=pinned)

        # collect's factors: each scene's scalars as LayerAverager.collect computes them, repeated over its layers
        def per_layer(values) -> np.ndarray:
            return np.repeat(np.array(values, dtype=np.float64), self.layer_counts)

        self._area_factor = per_layer([a.diameter**2 / FIXED_POINT_SCALE for a in self.averagers])
        self._cell_area = per_layer([a.periodic_length * a.layer_height for a in self.averagers])
        self._density_divisor = per_layer([A2 * a.diameter**3 for a in self.averagers])
        ratios = [a.width_ratio for a in self.averagers]
        self._width_ratio = None if all(r is None for r in ratios) else per_layer([1.0 if r is None else r for r in ratios])
        self._per_layer = per_layer
        self._scales_used: list = [None] * self.scene_count

    def launch(self, positions: wp.array, velocities: wp.array, velocity_scales) -> None:
        """Average every scene whose velocity scale is given, in one launch, and start the copy of the moments to
        the host (not waited for: :meth:`collect`).

        Args:
            positions, velocities: ``wp.array`` of ``wp.vec2d`` or ``wp.vec2f`` on the
                averager's device, at least ``particle_count`` rows (the
                scenes' particles first, scene by scene) [m], [m/s].
            velocity_scales: (B,) each scene's u_scale of the fixed-point
                momenta [m/s] (finite and > 0: see :meth:`LayerAverager.compute`),
                or None for a scene left out of this update.
        """
        for name, array in (("positions", positions), ("velocities", velocities)):
            if not isinstance(array, wp.array) or array.dtype not in (wp.vec2d, wp.vec2f):
                raise ValueError(f"{name}: must be a wp.array of wp.vec2d or wp.vec2f")
            if array.device != self.device:
                raise ValueError(f"{name}: on device {array.device}, the averager is on {self.device}")
            if array.shape[0] < self.particle_count:
                raise ValueError(f"{name}: {array.shape[0]} rows, the scenes have {self.particle_count} particles")
        if positions.dtype != velocities.dtype:
            raise ValueError(f"positions ({positions.dtype}) and velocities ({velocities.dtype}): must have one dtype")
        if len(velocity_scales) != self.scene_count:
            raise ValueError(f"velocity_scales: {len(velocity_scales)} for {self.scene_count} scenes")
        host = self._scales_host.numpy()
        host[:] = 0.0
        used = []
        for s, scale in enumerate(velocity_scales):
            if scale is not None:
                scale = float(scale)
                if not (math.isfinite(scale) and scale > 0.0):
                    raise ValueError(f"velocity_scales[{s}] = {scale!r}: must be finite and > 0 [m/s], or None")
                host[s] = (FIXED_POINT_SCALE / scale, FIXED_POINT_SCALE / scale**2)  # as LayerAverager.launch
            used.append(scale)
        self._scales_used = used
        wp.copy(self._scales, self._scales_host)
        self._moments.zero_()
        if self.particle_count > 0:
            wp.launch(layer_kernels.batched_layer_kernel(positions.dtype), dim=self.particle_count,
                      inputs=[positions, velocities, self.particle_count, self._scene_of, self._first_layer,
                              self._layer_count, self._geometry, self._scales, FIXED_POINT_SCALE],
                      outputs=[self._moments], device=self.device)
        wp.copy(self._moments_host, self._moments)

    def collect(self, synchronize: bool = True) -> list:
        """The :class:`LayerAverages` of the last :meth:`launch`, one per scene (None for a scene left out); their
        arrays are read-only views of arrays over all scenes' layers."""
        if synchronize:
            wp.synchronize_device(self.device)
        used = self._scales_used
        scale = [1.0 if u is None else u for u in used]
        fields = _layer_fields(self._moments_host.numpy().astype(np.float64), self._area_factor, self._cell_area,
                               self._density_divisor, self._width_ratio, self._per_layer(scale),
                               self._per_layer([u**2 for u in scale]))
        out = []
        for s, u in enumerate(used):
            if u is None:
                out.append(None)
                continue
            a = int(self.layer_offset[s])
            part = slice(a, a + int(self.layer_counts[s]))
            out.append(LayerAverages(*(f[part] for f in fields), velocity_scale=u))
        return out
