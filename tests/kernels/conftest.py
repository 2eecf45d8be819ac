"""Shared by the kernel tests: CUDA compilation with NVRTC for sm_90, on a machine without a GPU."""

import tempfile

import pytest
import warp as wp


def compile_for_sm90(module) -> bool:
    """Warp's CUDA C++ of ``module`` compiled by NVRTC for sm_90 into a scratch folder (raises if it fails)."""
    with tempfile.TemporaryDirectory() as folder:
        wp.compile_aot_module(module, arch=90, module_dir=folder)
    return True


@pytest.fixture(scope="session")
def nvrtc():
    """:func:`compile_for_sm90`; skips the test where this Warp build cannot compile CUDA (no NVRTC)."""

    @wp.kernel(enable_backward=False, module="unique")
    def probe(a: wp.array(dtype=float)):
        a[wp.tid()] = 1.0

    try:
        compile_for_sm90(probe.module)
    except Exception as error:
        pytest.skip(f"Warp cannot compile CUDA here: {error}")
    return compile_for_sm90
