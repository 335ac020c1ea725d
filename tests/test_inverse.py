"""``invert``: spacing, ripple, monotonicity, exact ends, batching, agreement, gradients.

Every figure is measured with the independent references of ``problems.py``: ``s(t)`` of the
returned ``t`` comes from closed forms or mpmath, never from torcharc.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from problems import (
    ALL,
    F32,
    F64,
    INVERSIONS,
    PROBLEMS,
    TARGETS,
    TOL,
    case_marks,
    cases,
    curve,
    default_table,
    inverted,
    reference,
    reference_for_curve,
    ripple,
    slow,
    spacing_error,
    uniform_targets,
)

import torcharc


# ---------------------------------------------------------------------------- the figures
@pytest.mark.parametrize(("name", "method"), cases("spacing", ALL, INVERSIONS))
def test_spacing_error(name, method):
    """``max |s(t(s*)) - s*| / L`` over 1001 uniform targets meets the method's target."""
    err = spacing_error(name, method)
    assert err <= TOL["spacing"][method], f"{name}/{method}: spacing error {err:.2e}"


@pytest.mark.parametrize(("name", "method"), cases("ripple", ALL, ("newton", "table")))
def test_ripple(name, method):
    """``max |Δs_i / (L/1000) - 1|``: consecutive samples are evenly spaced."""
    rip = ripple(name, method)
    assert rip <= TOL["ripple"][method], f"{name}/{method}: ripple {rip:.2e}"


@pytest.mark.parametrize(("name", "method"), cases("float32", ALL, INVERSIONS, "float32"))
def test_float32_spacing(name, method):
    """Float32 curves: every method within 1e-5 of the length, no NaN, float32 out."""
    t = inverted(name, method, "float32")
    assert t.dtype == F32
    assert not bool(torch.isnan(t).any())
    assert float(t[0]) == 0.0 and float(t[-1]) == 1.0
    ref = reference(name)
    err = ref.spacing(t, uniform_targets(ref.length))
    assert err <= TOL["float32"], f"{name}/{method} float32: spacing error {err:.2e}"


@pytest.mark.parametrize(("name", "method"), cases("monotone", ALL, INVERSIONS))
def test_monotone_with_exact_ends(name, method):
    """``t(u)`` never decreases; ``t = 0`` at ``u = 0`` and ``t = 1`` at ``u = 1`` exactly."""
    t = inverted(name, method)
    assert bool((torch.diff(t) >= 0).all())
    assert float(t[0]) == 0.0 and float(t[-1]) == 1.0


@pytest.mark.parametrize("method", INVERSIONS)
@pytest.mark.parametrize("name", ["circle", "polyline", "cusp", "closed_loop"])
def test_exact_ends_at_absolute_distance(name, method):
    """``t(0) = 0`` and ``t(L) = 1`` exactly, ``L`` the method's own length."""
    c = curve(name)
    if method == "ode":
        table, L = None, torcharc.arc_length(c, method="ode")
    else:
        table = default_table(name) if method == "table" else torcharc.ArcLengthTable(
            c, tol=1e-6)
        L = table.length
    ends = torcharc.invert(c, torch.stack([torch.zeros_like(L), L]), method=method, table=table)
    assert ends.tolist() == [0.0, 1.0]


@pytest.mark.parametrize("name", ALL)
def test_methods_agree(name):
    """Table, ODE and Newton answers agree in ``s`` within the sum of their targets."""
    ref = reference(name)
    # runs that are slow or known to miss their own target are left to the spacing test
    ok = [m for m in INVERSIONS if not case_marks("spacing", name, m)]
    s = {m: ref.s(inverted(name, m).numpy()) for m in ok}
    failures = []
    for i, a in enumerate(ok):
        for b in ok[i + 1:]:
            gap = np.abs(s[a] - s[b]).max() / ref.length
            if gap > TOL["spacing"][a] + TOL["spacing"][b]:
                failures.append(f"{a} vs {b}: {gap:.2e}")
    assert not failures, failures


def test_spacing_figures_cover_every_hard_curve():
    """The issue's hard curves are all in the table, with the properties claimed for them."""
    hard = {n for n, p in PROBLEMS.items() if p.hard}
    assert {"cusp", "speed_ratio_300", "nearly_straight", "closed_loop", "bezier_degree7",
            "spline50_3d", "catmull_rom30", "catmull_rom30_x1e-6",
            "catmull_rom30_x1e6"} <= hard
    speed = reference("speed_ratio_300").speed(np.linspace(0, 1, 200001))
    assert 250 < speed.max() / speed.min() < 350
    assert reference("cusp").speed(np.array([0.5]))[0] == 0.0
    assert curve("closed_loop").closed
    assert curve("catmull_rom30").num_segments == 29
    seg = curve("spline50_3d").segment_control_points()
    assert seg.shape == (50, 4, 3)
    left = 3 * (seg[:-1, 3] - seg[:-1, 2]).norm(dim=-1)
    right = 3 * (seg[1:, 1] - seg[1:, 0]).norm(dim=-1)
    assert float((left / right).max()) > 10           # speed jumps at joins
    assert curve("bezier_degree7").degree == 7


# ---------------------------------------------------------------------------- batching
def _batch_with(name: str, size: int, seed: int = 5) -> tuple[torcharc.Bezier, int]:
    """``size`` different cubic Beziers with problem ``name`` at index ``size // 2 - 63``."""
    rng = np.random.default_rng(seed)
    base = np.array([[0.0, 0.0], [1.0, 1.5], [2.5, 1.5], [3.5, 0.0]])
    ctrl = base + 0.3 * rng.normal(size=(size, 4, 2))
    k = size // 2 - 63
    ctrl[k] = PROBLEMS[name].data
    return torcharc.Bezier(torch.from_numpy(ctrl)), k


def _check_alone_vs_batch(name: str, size: int, method: str, n: int) -> None:
    batch, k = _batch_with(name, size)
    alone = PROBLEMS[name].curve()
    u = torch.linspace(0.0, 1.0, n, dtype=F64)
    t_batch = torcharc.invert(batch, u, method=method, normalized=True)
    t_alone = torcharc.invert(alone, u, method=method, normalized=True)
    assert t_batch.shape == (size, n)
    ref = reference(name)
    target = u.numpy() * ref.length
    gap = np.abs(ref.s(t_batch[k].numpy()) - ref.s(t_alone.numpy())).max() / ref.length
    assert gap <= TOL["spacing"][method]
    assert ref.spacing(t_batch[k], target) <= TOL["spacing"][method]
    # every other curve of the batch is sound too (monotone, exact ends)
    assert bool((torch.diff(t_batch, dim=-1) >= 0).all())
    assert bool((t_batch[:, 0] == 0).all()) and bool((t_batch[:, -1] == 1).all())


@pytest.mark.parametrize(("method", "n"), [("table", TARGETS), ("newton", TARGETS), ("ode", 11)])
def test_alone_equals_inside_batch_of_100(method, n):
    """A curve with a slow turn answers the same alone and among 99 others."""
    _check_alone_vs_batch("speed_ratio_300", 100, method, n)


@pytest.mark.parametrize(("method", "n"), [("table", TARGETS), ("newton", TARGETS), ("ode", 11)])
@pytest.mark.parametrize("name", ["speed_ratio_300", "cusp"])
@slow
def test_alone_equals_inside_batch_of_1000(name, method, n):
    """The same with 999 other curves (the issue's batch size)."""
    _check_alone_vs_batch(name, 1000, method, n)


@pytest.mark.parametrize("method", [
    pytest.param(m, marks=case_marks("targets", "speed_ratio_300", m)) for m in INVERSIONS])
def test_batched_targets_per_curve(method):
    """Per-curve targets ``(*batch, N)`` give each curve its own answer."""
    names = ("cusp", "speed_ratio_300", "nearly_straight")
    c = torcharc.Bezier(torch.stack([torch.from_numpy(PROBLEMS[n].data) for n in names]))
    refs = [reference(n) for n in names]
    rng = np.random.default_rng(3)
    frac = np.sort(rng.uniform(0, 1, (3, 17)), axis=-1)
    s = torch.from_numpy(frac * np.array([r.length for r in refs])[:, None])
    t = torcharc.invert(c, s, method=method)
    assert t.shape == (3, 17)
    errors = [np.abs(r.s(t[i].numpy()) - s[i].numpy()).max() / r.length
              for i, r in enumerate(refs)]
    assert max(errors) <= TOL["spacing"][method], errors


@pytest.mark.parametrize("grid", ["shared", "per_query"])
def test_ode_grids(grid):
    """Both ODE layouts meet the ODE target, on shared targets and (per_query) per-curve ones."""
    name = "bezier_degree7"
    ref = reference(name)
    s = torch.from_numpy(uniform_targets(ref.length, 201))
    t = torcharc.invert(curve(name), s, method="ode", grid=grid)
    assert ref.spacing(t, s.numpy()) <= TOL["spacing"]["ode"]
    if grid == "per_query":
        c = torcharc.Bezier(curve(name).control_points.expand(2, 8, 2))
        t2 = torcharc.invert(c, torch.stack([s, s.flip(0)]), method="ode", grid=grid)
        assert ref.spacing(t2[1].flip(0), s.numpy()) <= TOL["spacing"]["ode"]


# ---------------------------------------------------------------------------- comparisons
def test_compare_inversions_per_curve():
    """Per-curve figures match an independent measurement of the same ``t``."""
    names = ("bezier_degree7",)
    c7 = PROBLEMS["bezier_degree7"].curve()
    rng = np.random.default_rng(11)
    other = torch.from_numpy(rng.normal(size=(8, 2)))
    c = torcharc.Bezier(torch.stack([c7.control_points, other]))
    refs = [reference(names[0]), reference_for_curve(torcharc.Bezier(other))]
    out = torcharc.diagnostics.compare_inversions(c, n=201, methods=("table", "ode", "newton"))
    assert set(out) == {"t", "spacing_error", "divergence", "error", "u", "time", "cost"}
    u = np.linspace(0, 1, 201)
    for m in ("table", "ode", "newton"):
        assert out["t"][m].shape == (2, 201)
        assert out["spacing_error"][m].shape == (2,)
        for i, r in enumerate(refs):
            mine = r.spacing(out["t"][m][i], u * r.length)
            assert abs(float(out["spacing_error"][m][i]) - mine) <= 1e-13
            assert mine <= TOL["spacing"][m]
    for (a, b), d in out["divergence"].items():
        assert d.shape == (2,)
        torch.testing.assert_close(d, (out["t"][a] - out["t"][b]).abs().amax(-1))
    assert set(out["divergence"]) == {("table", "ode"), ("table", "newton"), ("ode", "newton")}


# ---------------------------------------------------------------------------- properties
def _random_curve(kind: str, seed: int) -> torcharc.Curve:
    rng = np.random.default_rng(seed)
    if kind == "bezier":
        return torcharc.Bezier(torch.from_numpy(rng.normal(size=(int(rng.integers(3, 7)), 2))))
    pts = np.cumsum(rng.normal(size=(int(rng.integers(3, 6)), 2)), axis=0)
    return torcharc.CatmullRom(torch.from_numpy(pts), alpha=float(rng.choice([0.0, 0.5, 1.0])))


@settings(max_examples=6, deadline=None, derandomize=True)
@given(kind=st.sampled_from(["bezier", "catmull_rom"]), seed=st.integers(0, 2**31 - 1))
def test_s_of_t_of_s_is_s(kind, seed):
    """``s(t(s)) = s`` on random Bezier and Catmull-Rom curves, table and Newton."""
    c = _random_curve(kind, seed)
    ref = reference_for_curve(c)
    s = torch.linspace(0.0, ref.length, 41, dtype=F64)
    for method in ("table", "newton"):
        t = torcharc.invert(c, s, method=method)
        assert ref.spacing(t, s.numpy()) <= TOL["spacing"][method], method


# ---------------------------------------------------------------------------- gradients
def _tiny_ctrl() -> torch.Tensor:
    return torch.tensor([[0.0, 0.0], [1.0, 2.0], [3.0, 1.5]], dtype=F64, requires_grad=True)


@pytest.mark.parametrize("method", INVERSIONS)
def test_gradcheck_wrt_control_points(method):
    """Gradients of ``t(s)`` with respect to the control points (implicit function theorem)."""
    u = torch.tensor([0.2, 0.55, 0.9], dtype=F64)

    def f(ctrl):
        return torcharc.invert(torcharc.Bezier(ctrl), u, method=method, normalized=True)

    atol = 1e-5 if method == "ode" else 1e-7
    assert torch.autograd.gradcheck(f, (_tiny_ctrl(),), eps=1e-6, atol=atol, rtol=1e-4)


@pytest.mark.parametrize("method", INVERSIONS)
def test_gradcheck_wrt_targets(method):
    c = torcharc.Bezier(_tiny_ctrl().detach())
    s = torch.tensor([0.3, 1.7, 3.2], dtype=F64, requires_grad=True)
    atol = 1e-5 if method == "ode" else 1e-7
    assert torch.autograd.gradcheck(lambda x: torcharc.invert(c, x, method=method),
                                    (s,), eps=1e-6, atol=atol, rtol=1e-4)


@pytest.mark.parametrize("method", INVERSIONS)
def test_dt_ds_is_inverse_speed(method):
    """``∂t/∂s = 1/‖P'(t)‖``, with the speed from the reference, not from torcharc."""
    name = "bezier_degree7"
    ref = reference(name)
    s = torch.tensor(np.linspace(0.05, 0.95, 7) * ref.length, requires_grad=True)
    t = torcharc.invert(curve(name), s, method=method)
    (g,) = torch.autograd.grad(t.sum(), s)
    expected = 1.0 / ref.speed(t.detach().numpy())
    # The table's slope is exact at its knots; between them it is the slope of an
    # interpolant accurate to tol = 1e-10 of L, good to ~1e-7.
    np.testing.assert_allclose(g.numpy(), expected, rtol=2e-7 if method == "table" else 1e-7)


@pytest.mark.parametrize("method", INVERSIONS)
def test_gradients_finite_at_cusp(method):
    """Targets at and around the cusp (‖P'‖ = 0) give finite gradients."""
    ctrl = torch.from_numpy(PROBLEMS["cusp"].data).clone().requires_grad_(True)
    u = torch.tensor([0.0, 0.25, 0.5, 0.75, 1.0], dtype=F64, requires_grad=True)
    t = torcharc.invert(torcharc.Bezier(ctrl), u, method=method, normalized=True)
    assert bool(torch.isfinite(t).all())
    ga, gu = torch.autograd.grad(t.sum(), (ctrl, u))
    assert bool(torch.isfinite(ga).all()) and bool(torch.isfinite(gu).all())
