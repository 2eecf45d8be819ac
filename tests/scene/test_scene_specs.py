"""Scene sections: every bad field is refused with the field, the value and the rule."""

import math

import pytest

from warpflow import derived
from warpflow.scene import DomainSpec, FluidSpec, Scene, SceneError


@pytest.mark.parametrize(
    "section, field, value, fragment",
    [
        ("particles", "diameter", 0.0, "particles.diameter = 0.0: must be a finite number > 0"),
        ("particles", "diameter", -1e-3, "particles.diameter = -0.001"),
        ("particles", "density", math.nan, "particles.density = nan: must be finite"),
        ("particles", "density", math.inf, "must be finite"),
        ("contact", "normal_stiffness", 0.0, "contact.normal_stiffness = 0.0: must be a finite number > 0"),
        ("contact", "tangential_stiffness", -5.0, "contact.tangential_stiffness"),
        ("contact", "friction_angle", 90.0, "contact.friction_angle = 90.0: must lie in [0.0, 90.0)"),
        ("contact", "friction_angle", -1.0, "contact.friction_angle = -1.0"),
        ("contact", "slip_dashpot", "sometimes", "contact.slip_dashpot = 'sometimes': must be one of 'keep', 'drop'"),
        ("contact", "side_wall_friction_coefficient", -0.1, "contact.side_wall_friction_coefficient = -0.1"),
        ("contact", "side_wall_friction_coefficient", 0.4,
         "contact.side_wall_load_fraction = 0.0: must be > 0 together with the other"),
        ("contact", "side_wall_load_fraction", 0.1, "contact.side_wall_friction_coefficient = 0.0: must be > 0 together"),
        ("contact", "side_wall_load_fraction", 1.5, "contact.side_wall_load_fraction = 1.5: must lie in [0.0, 1.0]"),
        ("domain", "length", -0.1, "domain.length = -0.1"),
        ("domain", "gravity_model", "magic", "domain.gravity_model = 'magic': must be one of 'buoyant', 'steady', 'paper'"),
        ("numerics", "time_step", 0.0, "numerics.time_step = 0.0"),
        ("numerics", "device", "tpu", "numerics.device = 'tpu'"),
        ("numerics", "precision", "float16", "numerics.precision = 'float16'"),
        ("bed", "spacing", 2.0, "bed.spacing = 2.0: must lie in (0, 2) diameters"),
        ("fluid", "layer_count", 1, "fluid.layer_count = 1: must be an integer >= 2"),
        ("fluid", "drag_law", "stokes", "fluid.drag_law = 'stokes'"),
    ],
)
def test_bad_fields_are_refused_with_field_value_and_rule(section, field, value, fragment):
    data = {section: {field: value}}
    with pytest.raises(SceneError) as err:
        Scene.from_dict(data)
    assert fragment in str(err.value)


@pytest.mark.parametrize(
    "section, field, options",
    [
        (DomainSpec, "gravity_model", derived.GRAVITY_OPTIONS),
        (FluidSpec, "mixing_length", derived.MIXING_LENGTH_OPTIONS),
        (FluidSpec, "bed_mixing_length", derived.BED_MIXING_LENGTH_OPTIONS),
        (FluidSpec, "drag_law", derived.DRAG_LAWS),
        (FluidSpec, "above_surface", derived.ABOVE_SURFACE_OPTIONS),
    ],
)
def test_choice_options_are_those_of_derived(section, field, options):
    """Every option warpflow.derived names is accepted, and the refusal lists exactly those."""
    for option in options:
        assert getattr(section(**{field: option}), field) == option
    with pytest.raises(SceneError) as err:
        section(**{field: "no-such-option"})
    assert str(err.value).endswith("must be one of " + ", ".join(repr(o) for o in options))


@pytest.mark.parametrize("width", [5e-324, 1e-3, 2.17e-3])
def test_a_channel_narrower_than_a_grain_is_refused_by_the_scene(width):
    """fluid.channel_width in (0, d): the scene refuses it before any compute (the scene fuzz found 5e-324 passing
    the scene and failing later in the fluid); 0 (the slab) and W >= d are accepted."""
    from warpflow.presets import preset

    base = preset("paper-tau1.0")
    d = base.particles.diameter
    with pytest.raises(SceneError, match="fluid.channel_width"):
        base.replace(fluid={"channel_width": width})
    assert base.replace(fluid={"channel_width": 0.0}).fluid.channel_width == 0.0
    assert base.replace(fluid={"channel_width": d}).fluid.channel_width == d
