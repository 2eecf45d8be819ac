import os
import tempfile

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

try:  # the same examples on every run (CI must not depend on luck); WARPFLOW_HYPOTHESIS_PROFILE=explore draws new ones
    from hypothesis import settings

    settings.register_profile("deterministic", derandomize=True)
    settings.register_profile("explore", derandomize=False)
    settings.load_profile(os.environ.get("WARPFLOW_HYPOTHESIS_PROFILE", "deterministic"))
except ImportError:  # pragma: no cover - hypothesis is a test extra
    pass


def _cuda_available() -> bool:
    try:
        import warp as wp

        from warpflow.log import init_warp

        init_warp()  # quiet: no banner, no module-load lines, no CUDA-driver line on a CPU machine
        return wp.get_cuda_device_count() > 0
    except Exception:
        return False


CUDA = _cuda_available()
DEVICES = ["cpu"] + (["cuda:0"] if CUDA else [])


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "cpu_only(reason): a test that takes the device fixture but is CPU-only by nature; "
        "its CUDA case is skipped with the reason",
    )


@pytest.fixture(params=DEVICES)
def device(request):
    """Every available device: cpu always, cuda:0 where a GPU is present.

    A test marked ``@pytest.mark.cpu_only(reason)`` (CPU threads, the stored
    CPU reference) still takes this fixture, so that its CUDA case shows as a
    skip with the reason instead of being absent.
    """
    marker = request.node.get_closest_marker("cpu_only")
    if marker is not None and request.param != "cpu":
        pytest.skip(f"CPU only: {marker.args[0] if marker.args else marker.kwargs.get('reason', '')}")
    return request.param


requires_cuda = pytest.mark.skipif(not CUDA, reason="no CUDA device")


@pytest.fixture(autouse=True)
def _team_stays_a_team(monkeypatch):
    """A CPU team runs every chunk as a team in the tests (no probe of one thread, warpflow.stepper.PROBE_EVERY),
    so that the team tests test the team whatever the machine's load; tests/test_stepper.py tests the probes."""
    import warpflow.stepper

    monkeypatch.setattr(warpflow.stepper, "PROBE_EVERY", 0)


@pytest.fixture
def sigint_raises():
    """SIGINT raises KeyboardInterrupt in the main thread for the test (Python's default handler), however pytest
    was started: a shell starts a background job with SIGINT ignored, and Python then keeps it ignored."""
    import signal

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


# CUDA compilation with NVRTC for sm_90, on a machine without a GPU (the kernel tests)


def compile_for_sm90(module) -> bool:
    """Warp's CUDA C++ of ``module`` compiled by NVRTC for sm_90 into a scratch folder (raises if it fails)."""
    import warp as wp

    with tempfile.TemporaryDirectory() as folder:
        wp.compile_aot_module(module, arch=90, module_dir=folder)
    return True


@pytest.fixture(scope="session")
def nvrtc():
    """:func:`compile_for_sm90`; skips the test where this Warp build cannot compile CUDA (no NVRTC)."""
    import warp as wp

    @wp.kernel(enable_backward=False, module="unique")
    def probe(a: wp.array(dtype=float)):
        a[wp.tid()] = 1.0

    try:
        compile_for_sm90(probe.module)
    except Exception as error:
        pytest.skip(f"Warp cannot compile CUDA here: {error}")
    return compile_for_sm90
