"""The CUDA code of every kernel family compiles (NVRTC, sm_90), on a machine without a GPU.

CI never has a GPU, and a GPU is lent only at times; the CUDA cases of tests/test_stepper.py run only there.
What can be checked without one is that Warp generates CUDA C++ for each kernel that NVRTC accepts: the substep
with every compile-time option on (one scene and a batched ensemble, float64 and float32, CUDA's slot-major
layout), the neighbour lists, the layer moments.  Which options a scene compiles in is chosen per scene
(``make_step_kernel``), so the union of the options is the code a GPU run can meet.  Skips where this Warp
build has no NVRTC.
"""

import re

import pytest
import warp as wp

from warpflow.kernels import layers as layer_kernels
from warpflow.kernels.neighbours import make_batched_neighbour_kernels, make_neighbour_kernels
from warpflow.kernels.substep import make_step_kernel

#: every option of make_step_kernel on at once (drag: the law with the most terms, Dallavalle's)
EVERY_OPTION = dict(keep_slip_dashpot=True, interpolated_contact_timing=True, clamp_tensile=True, with_fluid=True,
                    drag_law="dallavalle", hindrance=True, dry_above_surface=True, record_forces=True,
                    record_collisions=True, check_stability=True, flat_wall=True, turbulent_fluctuations=True,
                    spanwise_fluctuations=True, side_wall_friction=True)


@pytest.mark.parametrize("scalar", [wp.float64, wp.float32], ids=["float64", "float32"])
@pytest.mark.parametrize("batched", [False, True], ids=["scene", "ensemble"])
def test_the_substep_with_every_option_compiles_for_cuda(nvrtc, scalar, batched):
    kernel = make_step_kernel(scalar, slot_major=True, batched=batched, **EVERY_OPTION)
    nvrtc(kernel.module)
    # and the other branch of each two-way option (the dashpot dropped in slip, the drag law without Re)
    other = make_step_kernel(scalar, slot_major=True, batched=batched, **{**EVERY_OPTION, "keep_slip_dashpot": False,
                                                                           "drag_law": "constant", "dry_above_surface": False})
    assert other.module is not kernel.module
    nvrtc(other.module)


@pytest.mark.parametrize("scalar", [wp.float64, wp.float32], ids=["float64", "float32"])
def test_the_neighbour_lists_compile_for_cuda(nvrtc, scalar):
    for kernels in (make_neighbour_kernels(scalar, slot_major=True), make_batched_neighbour_kernels(scalar, slot_major=True)):
        for kernel in kernels:
            nvrtc(kernel.module)


def test_the_layer_moments_compile_for_cuda(nvrtc):
    nvrtc(layer_kernels.max_particle_speed.module)
    for vec2 in (wp.vec2d, wp.vec2f):
        nvrtc(layer_kernels.batched_layer_kernel(vec2).module)


def test_a_register_cap_reaches_the_cuda_code_and_compiles(nvrtc, tmp_path):
    """``cuda_max_registers`` becomes ``__maxnreg__`` (Warp's ``WP_MAXNREG``) on the substep's CUDA entry point, and
    NVRTC accepts it; without it no cap is written (the compiler's choice)."""
    capped = make_step_kernel(wp.float64, slot_major=True, cuda_max_registers=64)
    uncapped = make_step_kernel(wp.float64, slot_major=True)
    sources = {}
    for name, kernel in (("capped", capped), ("uncapped", uncapped)):
        folder = tmp_path / name
        wp.compile_aot_module(kernel.module, arch=90, module_dir=str(folder))  # NVRTC: raises if it fails
        sources[name] = "".join(p.read_text() for p in folder.rglob("*.cu"))
    assert re.findall(r"WP_MAXNREG\(\d+\)", sources["capped"]) == ["WP_MAXNREG(64)"]
    assert re.findall(r"WP_MAXNREG\(\d+\)", sources["uncapped"]) == []
