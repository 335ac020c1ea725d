"""Shared fixtures: dtypes, devices and the per-dtype tolerance table."""

from __future__ import annotations

import pytest
import torch

CUDA = torch.cuda.is_available()

#: Tolerances for comparisons against closed forms, by dtype (``rtol``, ``atol``).
TOLERANCES = {
    torch.float32: {"rtol": 1e-5, "atol": 1e-5},
    torch.float64: {"rtol": 1e-12, "atol": 1e-12},
}

DTYPES = [pytest.param(torch.float32, id="float32"), pytest.param(torch.float64, id="float64")]

#: "cpu", plus "cuda" which runs when a GPU is present and is skipped otherwise.
DEVICES = [
    pytest.param("cpu", id="cpu"),
    pytest.param("cuda", id="cuda", marks=[
        pytest.mark.cuda, pytest.mark.skipif(not CUDA, reason="needs a CUDA device")]),
]


# ---------------------------------------------------------------------------- quick selection
#: Suites left out of the quick selection, ``python -m pytest -m "not heavy"``: the property
#: and real-data suites (hypothesis, fonts), the benchmark, example and documentation runs,
#: the command line in subprocesses, compiled and multi-process training, second
#: derivatives. The full run (``python -m pytest``) still runs all of them.
HEAVY_MODULES = frozenset({
    "test_properties", "test_ragged_properties", "test_glyphs", "test_exactness",
    "test_benchmarks", "test_examples", "test_docs_code", "test_docs_figures", "test_docs_site",
    "test_cli", "test_cli_motion", "test_compare", "test_readme", "test_compile", "test_ddp",
    "test_second_derivatives",
})
#: Single tests (all their parametrisations) left out too: the heaviest of the other suites,
#: by a timed run (fresh interpreters and spawned workers, mpmath references, every family
#: by ODE, gradchecks through a whole inversion).
HEAVY_TESTS = frozenset({
    ("test_seams", "test_every_module_imports_first_in_a_fresh_interpreter"),
    ("test_pickle", "test_dataloader_with_spawned_workers_returns_curve_samples"),
    ("test_progress", "test_demo_and_gif_writers_run_without_tqdm"),
    ("test_plot", "test_matplotlib_is_imported_lazily"),
    ("test_ragged", "test_inversion_is_each_curve_alone_shared_and_per_curve"),
    ("test_ragged", "test_lengths_are_each_curve_alone"),
    ("test_arclength", "test_reference_matches_direct_mpmath"),
    ("test_ode", "test_zero_speed_ends_and_zero_length_segments"),
    ("test_ode", "test_backends_agree_on_every_family"),
    ("test_quadrature_cap", "test_long_random_walk_meets_tolerance_without_warning"),
    ("test_gauss_table", "test_max_size_grows_with_the_pieces_so_long_splines_stay_accurate"),
    ("test_gauss_table", "test_near_cusp_cubic_alone_meets_the_tolerance_without_a_warning"),
    ("test_gradients", "test_gradcheck_reparametrize"),
    ("test_gradients", "test_gradcheck_sample_constant_speed"),
    ("test_interval_speeds", "test_table_gradients_are_those_of_its_answers"),
    ("test_io_svg", "test_lengths_of_shipped_files_match_svg_lengths"),
})


def is_heavy(module: str, test: str) -> bool:
    """Whether the test function ``test`` of ``module`` is left out of the quick selection."""
    return module in HEAVY_MODULES or (module, test) in HEAVY_TESTS


def pytest_collection_modifyitems(config, items):
    """Mark ``heavy`` every test of ``HEAVY_MODULES`` and every one in ``HEAVY_TESTS``."""
    for item in items:
        name = getattr(item, "originalname", None) or item.name.split("[")[0]
        if is_heavy(item.path.stem, name):
            item.add_marker(pytest.mark.heavy)


@pytest.fixture(params=DTYPES)
def dtype(request) -> torch.dtype:
    """Each floating dtype torcharc supports."""
    return request.param


@pytest.fixture(params=DEVICES)
def device(request) -> torch.device:
    """Each available device."""
    return torch.device(request.param)


@pytest.fixture
def tol(dtype) -> dict:
    """``rtol``/``atol`` for ``torch.testing.assert_close`` at the current ``dtype``."""
    return TOLERANCES[dtype]


@pytest.fixture
def tolerances() -> dict:
    """The whole tolerance table, keyed by dtype."""
    return TOLERANCES


# ---------------------------------------------------------------------------- hypothesis profiles
# The property suites (test_properties.py, test_glyphs.py) run under PROPERTY_PROFILE:
# "properties" (default, CI: derandomised, few examples, no shrinking, so a known failure
# costs one example), "dev" (derandomised, more examples, shrinking: finds minimal failing
# examples) or "slow" (TORCHARC_SLOW=1 or HYPOTHESIS_PROFILE=slow: random, many examples).
import os  # noqa: E402

from hypothesis import HealthCheck, Phase, settings  # noqa: E402

_PROPERTY_BASE = dict(deadline=None, print_blob=True,
                      suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                             HealthCheck.filter_too_much,
                                             HealthCheck.differing_executors])
settings.register_profile("properties", derandomize=True, database=None,
                          phases=(Phase.explicit, Phase.generate), report_multiple_bugs=False,
                          **_PROPERTY_BASE)
settings.register_profile("dev", derandomize=True, database=None, **_PROPERTY_BASE)
settings.register_profile("slow", **_PROPERTY_BASE)

PROPERTY_PROFILE = os.environ.get("HYPOTHESIS_PROFILE") or (
    "slow" if os.environ.get("TORCHARC_SLOW", "") not in ("", "0") else "properties")
if os.environ.get("HYPOTHESIS_PROFILE"):
    settings.load_profile(PROPERTY_PROFILE)

#: Examples per test, as a multiple of each test's count, by profile (``TORCHARC_EXAMPLES``
#: overrides it).
_EXAMPLES = {"properties": 1, "dev": 4, "slow": 30}
_FACTOR = int(os.environ.get("TORCHARC_EXAMPLES", _EXAMPLES.get(PROPERTY_PROFILE, 1)))


def examples(n: int) -> settings:
    """Settings of the active profile with ``n`` examples per unit of its factor."""
    return settings(settings.get_profile(PROPERTY_PROFILE), max_examples=max(1, n * _FACTOR))


# ---------------------------------------------------------------------------- promises
# What each method promises in float64, against an independent reference; the property
# suites and the real-data (glyph) tests hold every method to these.
from torcharc.arclength.table import default_table_tol  # noqa: E402

#: Spacing error ``max |s_ref(t(u)) - u·L| / L`` of each inversion method.
SPACING = {"table": default_table_tol(torch.float64), "newton": 1e-12, "ode": 1e-7}
#: Relative length error of each length method.
LENGTH = {"quadrature": 1e-12, "table": 1e-12, "ode": 1e-9}
#: Relative error of ``s(t)`` (the table's comes from its interpolant).
S_OF_T = {"quadrature": 1e-12, "table": 1e-9, "ode": 1e-9}


# ---------------------------------------------------------------------------- hang guard
import contextlib  # noqa: E402
import signal  # noqa: E402
import threading  # noqa: E402

#: Seconds one call into torcharc may take in the property and glyph suites before it counts
#: as a hang (``TORCHARC_CALL_TIMEOUT``).
CALL_TIMEOUT = float(os.environ.get("TORCHARC_CALL_TIMEOUT", "20"))


class CallTimeout(Exception):
    """A call did not return within its time limit."""


@contextlib.contextmanager
def time_limit(what: str, seconds: float | None = None):
    """Raise `CallTimeout` if the body runs longer than ``seconds`` (default
    ``CALL_TIMEOUT``), so a call that never returns fails its test instead of blocking.

    Uses ``SIGALRM`` (main thread, Unix); elsewhere the body runs unguarded. Python runs the
    handler between bytecodes, so a loop of small tensor operations is interrupted; a single
    long kernel is not.
    """
    seconds = CALL_TIMEOUT if seconds is None else seconds
    usable = hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()
    if not usable or seconds <= 0:
        yield
        return

    def expire(signum, frame):
        raise CallTimeout(f"{what} did not return within {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
