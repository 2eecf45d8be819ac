"""Layer-averaged fluid of the DEM-flow coupling, eqs (8)-(16) of model.md.

The fluid is steady and streamwise uniform: one velocity U_j per layer of a
grid of M layers of height dy = h / M on the bed top.  One concept per module:

- :mod:`~warpflow.fluid.params`: :class:`FluidParams`, :class:`FluidGrid`.
- :mod:`~warpflow.fluid.layers`: :class:`LayerAverager`, the Warp layer
  averages C_j, nu_g_j of eqs (13)-(14); :class:`BatchedLayerAverager`, those
  of many scenes in one launch.
- :mod:`~warpflow.fluid.interpolation`: layer values at a particle and the
  adjoint that hands the drag reaction back to the layers.
- :mod:`~warpflow.fluid.drag`: the drag law of eq (10).
- :mod:`~warpflow.fluid.mixing`: the mixing length of eq (12), the stress
  coefficient of eq (11).
- :mod:`~warpflow.fluid.residual`: the discrete eq (9) and its Jacobian.
- :mod:`~warpflow.fluid.solver`: Newton's method, the stress split of
  eqs (15)-(16).
- :mod:`~warpflow.fluid.batched`: the same solve for many scenes at once,
  each bit-identical to its own (:func:`solve_fluid_batch`; the batched
  residual is :mod:`~warpflow.fluid.batch_problem`).
- :mod:`~warpflow.fluid.device_grains`: the solve's per-grain drag and its
  reaction on a Warp device, bit-identical between a scene alone and in a
  batch (``GRAIN_PASS``: which runs take which path).
- :mod:`~warpflow.fluid.device_newton`: the whole Newton solve on the device,
  a thread per scene (CUDA runs' default).
- :mod:`~warpflow.fluid.reference`: slow numpy references for the tests.
- :mod:`~warpflow.fluid.checks`: argument checks shared by these.

Sign conventions: the drag on a particle is F = a C_D(Re) H(C) |w| w with
w = (U_p - u_p, -v_p) (eq 10); the fluid receives -F.  The shape factors and
option lists are defined in :mod:`warpflow.derived` and re-exported here.
"""

from warpflow.derived import (
    A2,
    A3,
    ABOVE_SURFACE_OPTIONS,
    BED_MIXING_LENGTH_OPTIONS,
    DRAG_LAWS,
    GRAVITY_OPTIONS,
    MIXING_LENGTH_OPTIONS,
    fluid_driving_beta,
    particle_driving_weight,
)
from warpflow.fluid.batched import solve_fluid_batch
from warpflow.fluid.drag import drag_speed_product, hindrance_factor, particle_drag
from warpflow.fluid.interpolation import interpolate_to_particles, interpolation_weights
from warpflow.fluid.layers import (
    FIXED_POINT_SCALE,
    MIN_VELOCITY_SCALE,
    BatchedLayerAverager,
    LayerAverager,
    LayerAverages,
    velocity_scale_of,
)
from warpflow.fluid.mixing import face_concentration, mixing_length_at_faces
from warpflow.fluid.params import FluidGrid, FluidParams
from warpflow.fluid.reference import layer_areas_reference
from warpflow.fluid.residual import fluid_residual
from warpflow.fluid.solver import FluidConvergenceError, FluidSolution, solve_fluid, total_stress

__all__ = [
    "A2",
    "A3",
    "ABOVE_SURFACE_OPTIONS",
    "BED_MIXING_LENGTH_OPTIONS",
    "DRAG_LAWS",
    "FIXED_POINT_SCALE",
    "GRAVITY_OPTIONS",
    "MIN_VELOCITY_SCALE",
    "MIXING_LENGTH_OPTIONS",
    "BatchedLayerAverager",
    "FluidConvergenceError",
    "FluidGrid",
    "FluidParams",
    "FluidSolution",
    "LayerAverager",
    "LayerAverages",
    "drag_speed_product",
    "face_concentration",
    "fluid_driving_beta",
    "fluid_residual",
    "hindrance_factor",
    "interpolate_to_particles",
    "interpolation_weights",
    "layer_areas_reference",
    "mixing_length_at_faces",
    "particle_drag",
    "particle_driving_weight",
    "solve_fluid",
    "solve_fluid_batch",
    "total_stress",
    "velocity_scale_of",
]
