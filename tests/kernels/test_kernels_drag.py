"""The drag of eq (10) in the substep (kernels/drag.py) against the numpy reference warpflow.fluid.particle_drag, and ``fluid.drag_law = "none"``.

- the fused kernel's drag equals the numpy reference to 1e-12 relative, for
  each drag law, hindrance and above-surface option;
- drag off (issue 9, item 7): a grain in a flowing fluid keeps its velocity
  under the buoyant weight alone, v(t) = v0 + (W / m) t, to rounding (1e-12
  relative: symplectic Euler is exact for a constant force), and the numpy
  reference gives zero.  That the fluid then feels no reaction:
  tests/test_coupling.py.
"""

import numpy as np
import pytest
from dem_scenes import D, drag_scene, wet_scene

from warpflow.coupling import fluid_params
from warpflow.fluid import particle_drag
from warpflow.fluid.params import FluidParams
from warpflow.presets import preset
from warpflow.scene import FluidSpec, Scene
from warpflow.simulation import Simulation


@pytest.mark.parametrize(
    "fluid",
    [
        FluidSpec(depth=0.02),
        FluidSpec(depth=0.02, drag_law="dallavalle", hindrance_exponent=2.4),
        FluidSpec(depth=0.02, drag_law="schiller_naumann", above_surface="submerged"),
        FluidSpec(depth=0.02, drag_law="dallavalle_linear", hindrance_exponent=3.1),
    ],
    ids=["constant", "dallavalle-hindered", "schiller-naumann-submerged", "dallavalle-linear-hindered"],
)
def test_kernel_drag_matches_the_numpy_reference(fluid, device):
    """Fast path (fused substep kernel) against warpflow.fluid.particle_drag: 1e-12 relative."""
    rng = np.random.default_rng(5)
    length = 0.1
    xs = np.arange(0.6 * D, length - 0.6 * D, 1.5 * D)
    pos = [(x, y) for x in xs for y in np.arange(-0.5e-3, 0.026, 2.9e-3)]  # some below the bed top, some above the surface
    # bed top y_b = -D/2 + D/2 = 0: the lowest row sits below it (still water), the top rows above y_s = 0.02
    pos = np.array(pos) + rng.uniform(-0.1, 0.1, (len(pos), 2)) * D
    pos = pos[pos[:, 1] > -0.5 * D]
    vel = rng.normal(0.0, 0.2, pos.shape)
    scene = drag_scene(pos, vel, fluid, device)
    sim = Simulation(scene)
    sim.run(steps=1)  # the first fluid solve, then one substep with drag
    state_y, state_u, state_v = pos[:, 1], vel[:, 0], vel[:, 1]
    expected_x, expected_y = particle_drag(state_y, state_u, state_v, sim.fluid.last.U, sim.fluid.last.C, fluid_params(scene))
    drag = sim.forces()[:, 2]
    assert np.any(expected_x != 0)
    assert np.any(expected_x == 0) == (fluid.above_surface == "dry")  # grains in air feel none
    scale = np.max(np.abs(expected_x))
    assert np.allclose(drag[:, 0], expected_x, rtol=1e-12, atol=1e-14 * scale)
    assert np.allclose(drag[:, 1], expected_y, rtol=1e-12, atol=1e-14 * scale)


def test_no_drag_leaves_the_buoyant_weight_alone(device):
    scene = wet_scene(0.05, device=device)
    sim = Simulation(scene)
    steps = 2000
    sim.run(steps=steps)
    assert np.all(sim.fluid.velocity > 0.0)  # the fluid was solved: clear water over a flat wall
    t = steps * scene.numerics.time_step
    weight = np.array(sim.model.weight)
    expected = np.array([0.05, 0.0]) + weight / scene.contact_scales.mass * t
    np.testing.assert_allclose(sim.velocities()[0], expected, rtol=1e-12, atol=1e-15)


def test_python_drag_is_zero_for_none():
    scene = preset("paper-tau1.0").replace(fluid={"drag_law": "none"})
    params = FluidParams.from_scene(scene)
    assert params.drag_law == "none"
    y = np.array([0.002, 0.005, 0.009])
    fx, fy = particle_drag(y, np.zeros(3), np.full(3, -0.1), np.linspace(0.1, 0.8, params.layer_count), np.full(params.layer_count, 0.3), params)
    assert np.all(fx == 0.0) and np.all(fy == 0.0)
    assert Scene.from_toml(scene.to_toml()) == scene
