"""Layer values at a particle's height, and the adjoint that hands the drag reaction back (model.md, eqs (9)-(10)).

U_j lives at the cell centres; at height y it is 0 below the bed, linear
from the wall (U = 0 at y_b) to U_0, linear between centres and U_{M-1}
above the top centre.  The DEM drag kernel (:mod:`warpflow.kernels.drag`)
uses the same interpolation, and the reaction on the fluid goes back to the
same two cells with the same weights, so momentum is exchanged exactly.
"""

from __future__ import annotations

import numpy as np

from warpflow.derived import ABOVE_SURFACE_OPTIONS
from warpflow.fluid.checks import check_choice, check_profile
from warpflow.fluid.params import FluidParams

__all__ = ["interpolation_weights", "gather", "deposit", "interpolate_to_particles"]


def interpolation_weights(y, bed_y: float, layer_height: float, layer_count: int, above_surface: str = "dry"):
    """Weights of the interpolation of cell values to heights ``y``.

    U at height y is ``w_lo * U[j_lo] + w_hi * U[j_hi]`` with U[-1] = 0 (the
    bed wall):

    - y < y_b: 0 (both weights 0);
    - y_b <= y < y_0: ``U_0 (y - y_b) / (dy/2)`` (j_lo = -1, the wall);
    - y_j <= y < y_{j+1}: linear between U_j and U_{j+1};
    - y >= y_{M-1}: U_{M-1} (zero gradient up to the surface, where tau_f = 0)
      (j_lo = j_hi = M-1, w_hi = 0);
    - y > y_s with ``above_surface="dry"``: no fluid (both weights 0).

    The same weights, used as an adjoint, put w_lo F on j_lo and w_hi F on j_hi
    (the wall share is dropped), so a particle never touches more than two
    adjacent cells.

    Args:
        y: heights [m], any shape.
        bed_y: y_b [m].
        layer_height: dy [m].
        layer_count: M.
        (``bed_y``, ``layer_height`` and ``layer_count`` may also be arrays
        of y's shape, one grid per height: the batched solve of many scenes,
        :mod:`warpflow.fluid.batched`; the arithmetic is the same.)
        above_surface: ``"dry"`` (default, as the scene's) or ``"submerged"``
            (the plain interpolation, U_{M-1} above the surface).

    Returns:
        ``(j_lo, w_lo, j_hi, w_hi)``: int64 and float64 arrays of y's shape.
    """
    check_choice("above_surface", above_surface, ABOVE_SURFACE_OPTIONS, owner=None)
    y = np.asarray(y, dtype=np.float64)
    position = (y - bed_y) / layer_height - 0.5  # in cells, 0 at y_0
    last = layer_count - 1
    with np.errstate(invalid="ignore"):
        j_lo = np.floor(np.clip(position, -1.0, np.asarray(last, dtype=np.float64))).astype(np.int64)
        w_hi = np.clip(position - j_lo, 0.0, 1.0)
    w_lo = 1.0 - w_hi
    j_hi = j_lo + 1
    wall = j_lo < 0
    w_hi = np.where(wall, np.clip(2.0 * (position + 0.5), 0.0, 1.0), w_hi)
    w_lo = np.where(wall, 1.0 - w_hi, w_lo)
    top = j_lo >= last
    j_lo = np.where(top, last, j_lo)
    j_hi = np.where(top, last, j_hi)
    w_lo = np.where(top, 1.0, w_lo)
    w_hi = np.where(top, 0.0, w_hi)
    no_fluid = y < bed_y
    if above_surface == "dry":
        no_fluid = no_fluid | (y > bed_y + layer_count * layer_height)
    no_fluid = no_fluid | ~np.isfinite(y)
    w_lo = np.where(no_fluid, 0.0, w_lo)
    w_hi = np.where(no_fluid, 0.0, w_hi)
    return j_lo, w_lo, j_hi, w_hi


def gather(values: np.ndarray, wall_value: float, j_lo, w_lo, j_hi, w_hi) -> np.ndarray:
    """Layer values at the heights of :func:`interpolation_weights`; ``wall_value`` is the one at j = -1."""
    extended = np.concatenate(([wall_value], values))
    return w_lo * extended[j_lo + 1] + w_hi * extended[j_hi + 1]


def deposit(j_lo, lo, j_hi, hi, layer_count: int) -> np.ndarray:
    """The adjoint of :func:`gather`: per-height shares ``lo`` on layer j_lo, ``hi`` on j_hi, summed per layer.

    ``lo``, ``hi`` are the already weighted values (w_lo F, w_hi F); the share
    of the bed wall (j = -1) is dropped.  Returns shape (M,).
    """
    size = layer_count + 1
    total = np.bincount(j_lo + 1, lo, minlength=size) + np.bincount(j_hi + 1, hi, minlength=size)
    return total[1:]  # index 0 is the bed wall, whose share is dropped


def interpolate_to_particles(y, velocity, concentration, params: FluidParams):
    """Fluid velocity U and concentration C at particle heights.

    U uses :func:`interpolation_weights` with ``params.above_surface`` (0 below
    the bed and, when ``"dry"``, above the surface).  C uses the same weights
    with the wall value C_0 (so C = C_0 below y_0 and also below the bed) and
    C_{M-1} above the surface; C only enters the hindrance of particles that
    feel drag.

    Args:
        y: particle centre heights [m], shape (N,).
        velocity: U_j [m/s], shape (M,).
        concentration: C_j [-], shape (M,).
        params: the fluid parameters.

    Returns:
        ``(U_p, C_p)``, float64 arrays of shape (N,).
    """
    y = np.asarray(y, dtype=np.float64)
    velocity = check_profile("velocity", velocity, params.layer_count)
    concentration = check_profile("concentration", concentration, params.layer_count)
    weights = interpolation_weights(y, params.bed_y, params.layer_height, params.layer_count, params.above_surface)
    fluid_velocity = gather(velocity, 0.0, *weights)
    c_weights = interpolation_weights(np.maximum(y, params.bed_y), params.bed_y, params.layer_height,
                                      params.layer_count, "submerged")
    return fluid_velocity, gather(concentration, concentration[0], *c_weights)
