"""The default table's interpolant (``interpolation="gauss"``): an integrated ``s(t)`` per
interval inverted by Newton. Accuracy against the SciPy references of ``tests/reference.py``
(independent of torcharc), gradients by gradcheck and by finite differences of the gradient,
and the limits that grow with the number of pieces."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import reference
import torch
from torch.autograd import gradcheck

import torcharc
from torcharc import methods
from torcharc.arclength import interpolant
from torcharc.arclength.table import default_interpolation, default_max_size

F64 = torch.float64
NEAR_CUSP = [[0.0, 0.0, 0.0], [1.0, 1e-3, 0.0], [-1.0, 1e-3, 0.0], [0.0, 1e-6, 0.0]]


def _spacing(ref, t: torch.Tensor) -> float:
    """``max |s(t_k) - u_k L| / L`` against the reference."""
    t = t.detach().double().numpy()
    u = np.linspace(0.0, 1.0, t.shape[-1])
    return float(np.abs(ref.s(t) - u * ref.length).max() / ref.length)


def test_the_default_table_is_gauss_and_fixed_size_or_chord_tables_hermite():
    assert default_interpolation("integrated", None, None) == "gauss"
    assert default_interpolation("integrated", 64, None) == "hermite"
    assert default_interpolation("integrated", 64, 1e-8) == "gauss"
    assert default_interpolation("chord", 200, None) == "hermite"
    curve = torcharc.Bezier(torch.tensor([[0.0, 0], [1, 2], [3, -1], [4, 1]], dtype=F64))
    assert torcharc.ArcLengthTable(curve).interpolation == "gauss"
    assert torcharc.ArcLengthTable(curve, size=16).interpolation == "hermite"
    assert torcharc.ArcLengthTable(curve, mode="chord").interpolation == "hermite"


def test_gauss_with_a_chord_table_is_an_error():
    curve = torcharc.Bezier(torch.tensor([[0.0, 0], [1, 2], [3, -1]], dtype=F64))
    with pytest.raises(ValueError, match="interpolation='gauss' integrates"):
        torcharc.ArcLengthTable(curve, mode="chord", interpolation="gauss")


@pytest.mark.parametrize("dtype, bound", [(torch.float64, 1e-10), (torch.float32, 1e-6)])
def test_default_table_meets_its_tolerance_on_random_splines(dtype, bound):
    g = torch.Generator().manual_seed(3)
    ctrl = torch.randn(6, 25, 2, generator=g, dtype=F64).cumsum(-2) * 0.3
    curve = torcharc.BezierSpline(ctrl.to(dtype))
    t = torcharc.sample_constant_speed(curve, 257).t
    for b in range(ctrl.shape[0]):
        assert _spacing(reference.bezier_spline(ctrl[b].numpy(), 3), t[b]) <= bound


def test_near_cusp_cubic_alone_meets_the_tolerance_without_a_warning():
    """Issue 16, target 4: the near-cusp cubic made the Hermite table stop at max_size."""
    ctrl = torch.tensor(NEAR_CUSP, dtype=F64)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        t = torcharc.sample_constant_speed(torcharc.Bezier(ctrl), 1001).t
    assert _spacing(reference.bezier(ctrl.numpy()), t) <= 1e-10


def test_a_near_cusp_cubic_does_not_widen_an_easy_batch_much():
    g = torch.Generator().manual_seed(0)
    easy = torch.randn(64, 4, 3, generator=g, dtype=F64)
    both = torch.cat([easy[:-1], torch.tensor(NEAR_CUSP, dtype=F64)[None]])
    alone = torcharc.ArcLengthTable(torcharc.Bezier(easy)).size
    with_hard = torcharc.ArcLengthTable(torcharc.Bezier(both)).size
    assert with_hard <= 4 * alone


def test_max_size_grows_with_the_pieces_so_long_splines_stay_accurate():
    """Issue 16, target 5: a long spline is as accurate as a short one, with no warning
    (its table needs more than the old fixed cap of 16,384 intervals)."""
    assert default_max_size(100_000) > 100_000 * 8
    g = torch.Generator().manual_seed(1)
    ctrl = torch.randn(3 * 6000 + 1, 2, generator=g, dtype=F64).cumsum(0)
    curve = torcharc.BezierSpline(ctrl)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        table = torcharc.ArcLengthTable(curve)
    assert table.size > 1 << 14
    t = table.t_of_s(torch.linspace(0, 1, 2001, dtype=F64), normalized=True)
    # Reference on a few hundred segments around the queries (the whole path is slow).
    ref = reference.bezier_spline(ctrl.numpy(), 3)
    pick = np.arange(0, 2001, 97)
    s = ref.s(t.numpy()[pick])
    u = np.linspace(0.0, 1.0, 2001)[pick]
    assert float(np.abs(s - u * ref.length).max() / ref.length) <= 1e-10


def test_s_of_t_matches_the_reference():
    ctrl = torch.tensor([[0.0, 0.0], [1.0, 2.0], [3.0, -1.0], [4.0, 1.0]], dtype=F64)
    table = torcharc.ArcLengthTable(torcharc.Bezier(ctrl))
    t = torch.linspace(0, 1, 41, dtype=F64)
    ref = reference.bezier(ctrl.numpy())
    np.testing.assert_allclose(table.s_of_t(t).numpy(), ref.s(t.numpy()), rtol=0,
                               atol=1e-11 * ref.length)


def test_newton_on_the_series_inverts_it_to_rounding():
    g = torch.Generator().manual_seed(2)
    v = torch.rand(50, 12, generator=g, dtype=F64) + 0.05
    cols = interpolant.columns(v)
    k = torch.arange(50)
    cs = [c[k] for c in cols.unbind(0)]
    x = torch.rand(50, generator=g, dtype=F64)
    y = interpolant.invert([c.unsqueeze(-1) for c in cs], x.unsqueeze(-1), 12).squeeze(-1)
    F = interpolant.clenshaw([c for c in cs[:13]], 2 * y - 1)
    assert float((F - x).abs().max()) <= 1e-15


def _gauss_points(ctrl, u):
    curve = torcharc.Bezier(ctrl)
    return torcharc.ArcLengthTable(curve).t_of_s(u, normalized=True)


def test_gradcheck_through_the_gauss_table():
    ctrl = torch.tensor([[0.0, 0.0], [1.0, 2.0], [3.0, -1.0], [4.0, 1.0]], dtype=F64,
                        requires_grad=True)
    u = torch.tensor([0.1, 0.35, 0.6, 0.9], dtype=F64, requires_grad=True)
    assert gradcheck(_gauss_points, (ctrl, u), eps=1e-6, atol=1e-6, rtol=1e-5)
    s = torch.tensor([0.5, 2.0, 4.0], dtype=F64, requires_grad=True)
    assert gradcheck(lambda c, x: torcharc.ArcLengthTable(torcharc.Bezier(c)).s_of_t(x),
                     (ctrl, torch.tensor([0.2, 0.5, 0.8], dtype=F64, requires_grad=True)),
                     eps=1e-6, atol=1e-6, rtol=1e-5)
    del s


def test_second_derivatives_through_the_gauss_table_match_finite_differences():
    """The Hessian of f(P) = w · points(P) (the double backward of the lookup) against
    central differences of the gradient."""
    P = torch.tensor([[0.0, 0.0], [1.0, 2.0], [3.0, -1.0], [4.0, 1.0]], dtype=F64)
    w = torch.randn(9, 2, generator=torch.Generator().manual_seed(0), dtype=F64)

    def f(flat):
        curve = torcharc.Bezier(flat.view(4, 2))
        return (torcharc.sample_constant_speed(curve, 9).points * w).sum()

    def grad(flat):
        x = flat.clone().requires_grad_(True)
        return torch.autograd.grad(f(x), x)[0]

    x0 = P.flatten()
    H = torch.autograd.functional.hessian(f, x0)
    eps = 1e-5
    fd = torch.stack([(grad(x0 + eps * e) - grad(x0 - eps * e)) / (2 * eps)
                      for e in torch.eye(8, dtype=F64)])
    torch.testing.assert_close(H, fd, rtol=1e-5, atol=1e-6)


def test_table_config_defaults_leave_interpolation_and_max_size_to_the_table():
    config = methods.Table()
    assert config.interpolation is None and config.max_size is None
    with pytest.raises(ValueError, match="interpolation"):
        methods.Table(interpolation="cubic")


def test_a_target_just_past_a_cusp_knot_converges():
    """Regression: a Catmull-Rom curve that turns back (a cusp at t = 1/2, on a knot) and a
    target at the cusp; Newton from above on s ~ y² only halves its distance at first, and
    a fixed dozen steps left it 3e-8 of L away (the stragglers now iterate on alone)."""
    P = np.array([[9683.0, 9771.0, 10097.0], [9683.0152587890625, 9771.0, 10097.0],
                  [9683.0, 9771.0, 10097.0]])
    curve = torcharc.CatmullRom(torch.tensor(P)[None], alpha=1.0)
    t = torcharc.sample_constant_speed(curve, 1001).t
    assert _spacing(reference.catmull_rom(P, 1.0, False), t[0]) <= 1e-10


def _speed_samples(fn, n: int, dtype=F64) -> torch.Tensor:
    """Speed samples ``(1, n)`` of ``v(y) = fn(y)`` at the Gauss–Legendre nodes of [0, 1]."""
    y = (np.polynomial.legendre.leggauss(n)[0] + 1) / 2
    return torch.tensor(fn(y), dtype=dtype)[None]


@pytest.mark.parametrize("speed, inverse", [
    # F = y² and F = 1 - (1 - y)²: a zero speed at one end (the start is the limited cubic
    # there), inverses in closed form.
    (lambda y: 2 * y, np.sqrt),
    (lambda y: 2 * (1 - y), lambda x: 1 - np.sqrt(1 - x)),
    # A smooth speed (the quintic start): F = (y + y² + y³/3)·(3/7), solved by numpy.
    (lambda y: 1 + 2 * y + y * y, None),
])
def test_newton_on_the_series_matches_closed_form_inverses(speed, inverse):
    v = _speed_samples(speed, 12)
    cs = [c.expand(201).contiguous() for c in interpolant.columns(v).unbind(0)]
    x = torch.linspace(0, 1, 201, dtype=F64)
    y = interpolant.invert(cs, x, 12).numpy()
    if inverse is None:
        want = np.array([np.polynomial.polynomial.polyroots([-7 * xi / 3, 1, 1, 1 / 3])
                         for xi in x.numpy()])
        want = np.array([r[np.argmin(np.abs(r.imag) + np.abs(r.real - 0.5))].real
                         for r in want])
    else:
        want = inverse(x.numpy())
    # Next to a zero speed y ~ sqrt(x) is ill-conditioned (a rounding of F moves y by
    # ~sqrt(eps)), so F itself (what Newton solves) is held to rounding as well.
    F = interpolant.clenshaw(cs[:13], torch.tensor(2 * y - 1))
    assert float((F - x).abs().max()) <= 4e-16
    assert float(np.abs(y - want).max()) <= (2e-8 if inverse is not None else 4e-15)


def test_the_slope_columns_are_the_speed_over_the_length():
    """Newton's slope ``F' = v/Q(1)`` (power form) against the closed form of a quadratic
    speed, and the columns of an interval without length (``F = y``, ``F' = 1``)."""
    v = _speed_samples(lambda y: 1 + 2 * y + y * y, 12)
    cs = [c.expand(5).contiguous() for c in interpolant.columns(v).unbind(0)]
    y = torch.tensor([0.0, 0.2, 0.5, 0.9, 1.0], dtype=F64)
    want = (1 + 2 * y + y * y) / (1 + 1 + 1 / 3)
    # (The power form amplifies the coefficients' rounding by ~2^n: a slope good to 1e-12
    # changes Newton's rate, not its root, and the implicit gradient by its square.)
    torch.testing.assert_close(interpolant.slope(cs, y, 12), want, rtol=1e-12, atol=0)
    dead = [c.expand(5).contiguous() for c in interpolant.columns(torch.zeros(1, 12,
                                                                              dtype=F64))]
    torch.testing.assert_close(interpolant.slope(dead, y, 12), torch.ones_like(y))
    torch.testing.assert_close(interpolant.invert(dead, y, 12), y, rtol=0, atol=1e-16)


@pytest.mark.parametrize("dtype, steps, share", [(torch.float32, 1, 0.05),
                                                 (F64, 2, 0.01)])
def test_one_newton_step_in_float32_two_in_float64_suffice_for_most_queries(dtype, steps,
                                                                             share):
    """The lookup's cost: from the quintic start, the steps for all (1 in float32, 2 in
    float64) bring all but a few queries to rounding level (the cubic start left 40 % of
    the float32 and 20 % of the float64 queries moving after them)."""
    P = torch.rand(256, 4, 3, generator=torch.Generator().manual_seed(0), dtype=F64)
    table = torcharc.ArcLengthTable(torcharc.Bezier(P.to(dtype)))
    u = torch.linspace(0, 1, 1001, dtype=dtype).expand(256, -1).contiguous()
    k = table.locate(u * table.length.unsqueeze(-1))
    u0, u1 = (torch.gather(table.u_knots, -1, k + i) for i in (0, 1))
    x = ((u - u0) / (u1 - u0)).clamp(0, 1)
    n = interpolant.nodes_for(dtype)
    cs = table._per_interval("lookup_columns", k)
    assert interpolant.first_steps(dtype) == steps
    y = interpolant.invert(cs, x, n, iterations=steps)
    _, _, _, step = interpolant._newton_step(cs, x, y, torch.zeros_like(y),
                                             torch.ones_like(y), n)
    moving = float((step > 0.1 * torch.finfo(dtype).eps ** 0.5).double().mean())
    assert moving <= share


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_queries_next_to_a_zero_speed_converge_in_few_steps(dtype, monkeypatch):
    """A quadratic with its control point on an end point (a font's line written as a
    quadratic) has s(t) = L·t² from the start and L·(1 - (1-t)²) towards the end: Newton on
    s only halves its distance there, Newton on √s converges quadratically. Every answer is
    the closed form's to rounding, in a few steps for all queries together."""
    from torcharc.arclength import interpolant

    steps = []
    original = interpolant._newton_step

    def counting(*args, **kwargs):
        steps.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(interpolant, "_newton_step", counting)
    start = torcharc.Bezier(torch.tensor([[0.0, 0.0], [0.0, 0.0], [3.0, 4.0]], dtype=dtype))
    end = torcharc.Bezier(torch.tensor([[0.0, 0.0], [3.0, 4.0], [3.0, 4.0]], dtype=dtype))
    u = torch.linspace(0, 1, 1001, dtype=dtype)
    eps = torch.finfo(dtype).eps
    for curve, fraction in ((start, lambda t: t * t), (end, lambda t: 1 - (1 - t) ** 2)):
        steps.clear()
        t = torcharc.ArcLengthTable(curve).t_of_s(u, normalized=True).double()
        # The spacing error in s/L (a rounding of u moves t = √u by eps/(2√u) near 0).
        assert float((fraction(t) - u.double()).abs().max()) <= 8 * eps
        assert len(steps) <= 3, len(steps)          # plain Newton took 8 in float64


def test_free_slots_get_the_series_and_columns_of_a_zero_length_interval():
    """Where most slots of a batch are free (zero-width intervals at the end of a row), only
    the real intervals get series and lookup columns, and the free slots share one more:
    a zero series and the columns of ``F = y``; a lookup reads each slot's through the
    index. The real slots get what every slot would."""
    from torcharc.arclength import interpolant
    from torcharc.arclength.table import _series_and_columns

    g = torch.Generator().manual_seed(0)
    v = (torch.rand(3, 10, 12, generator=g, dtype=torch.float64) + 0.5).requires_grad_(True)
    real = torch.arange(10) < torch.tensor([[6], [2], [4]])         # 40 % of the slots
    series, cols, column = _series_and_columns(v, real)
    R = int(real.sum())
    assert series.shape == (13, R + 1) and cols.shape == (31, R + 1)
    assert column.shape == real.shape and (column[~real] == R).all()
    assert column[real].tolist() == list(range(R))
    # (The same to rounding: the products' kernels differ with the sizes.)
    torch.testing.assert_close(series[:, column[real]], interpolant.series(v)[:, real],
                               rtol=1e-13, atol=1e-13)
    torch.testing.assert_close(cols[:, column[real]],
                               interpolant.columns(v.detach())[:, real], rtol=1e-13,
                               atol=1e-13)
    assert (series[:, R] == 0).all()
    empty = interpolant.columns(torch.zeros(1, 12, dtype=torch.float64))
    torch.testing.assert_close(cols[:, R:], empty)
    # The series' gradient reaches the real slots' samples alone.
    series.sum().backward()
    assert (v.grad[~real] == 0).all() and (v.grad[real] != 0).any()
    # With most slots real, every slot has its own (no index).
    full = _series_and_columns(v.detach(), torch.arange(10) < torch.tensor([[9], [8], [7]]))
    assert full[2] is None and full[1].shape == (31, 3, 10)


def test_lookups_stop_a_hundredth_of_the_tolerance_from_their_series():
    """A default table's queries stop once their Newton step is under ``sqrt(tol/1000)``
    (`interpolant.converged_step`): each ``t`` is then within ``tol/100`` of ``L`` of the
    table's own series (``s_of_t``, evaluated directly), a hundredth of what the series
    itself may err; a table asked for 1e-14 inverts its series to rounding."""
    g = torch.Generator().manual_seed(4)
    P = torch.randn(128, 25, 2, generator=g, dtype=F64).cumsum(-2)
    curve = torcharc.BezierSpline(P, degree=3)
    u = torch.linspace(0, 1, 257, dtype=F64)
    for tol, bound in ((None, 1e-12), (1e-14, 2e-15)):
        table = torcharc.ArcLengthTable(curve, **({} if tol is None else {"tol": tol}))
        t = table.t_of_s(u, normalized=True)
        s = table.s_of_t(t)
        L = table.length.unsqueeze(-1)
        assert float(((s - u * L).abs() / L).max()) <= bound
    assert interpolant.converged_step(F64, 1e-10) == pytest.approx(10 ** -6.5)
    assert interpolant.converged_step(F64, None) == pytest.approx(0.1 * 2 ** -26)


def test_end_speeds_of_a_batch_with_free_slots_are_the_curves_own():
    """In a batch whose widest curve (a near-cusp) leaves most slots of the others free
    (their speed samples taken on the real intervals alone), every interval's ``speed`` and
    ``end_speed`` are the curve's speed at its ends seen from inside it, and a free slot's
    (at ``t = 1``) the speed at the curve's end."""
    from torcharc.arclength.gauss import PACKED_BELOW, speed_at_intervals

    g = torch.Generator().manual_seed(5)
    points = torch.randn(6, 13, 2, generator=g, dtype=torch.float64).cumsum(-2)
    points[0, :4] = torch.tensor([[0, 0], [1, 1e-3], [-1, 1e-3], [0, 1e-6]], dtype=torch.float64)
    curve = torcharc.BezierSpline(points)
    table = torcharc.ArcLengthTable(curve)
    lo, hi = table.t[..., :-1], table.t[..., 1:]
    real = hi > lo
    assert real.double().mean() < PACKED_BELOW and (~real).any()
    want = speed_at_intervals(curve, lo, hi, torch.tensor([0.0, 1.0], dtype=torch.float64))
    torch.testing.assert_close(table.speed[..., :-1][real], want[..., 0][real], rtol=1e-13,
                               atol=0)
    torch.testing.assert_close(table.end_speed[real], want[..., 1][real], rtol=1e-13, atol=0)
    at_end = curve.speed(torch.tensor([1.0], dtype=torch.float64))      # (6, 1)
    free_start = torch.where(~real, table.speed[..., :-1], at_end)
    free_end = torch.where(~real, table.end_speed, at_end)
    torch.testing.assert_close(free_start, at_end.expand_as(free_start), rtol=1e-13, atol=0)
    torch.testing.assert_close(free_end, at_end.expand_as(free_end), rtol=1e-13, atol=0)
    torch.testing.assert_close(table.speed[..., -1:], at_end, rtol=1e-13, atol=0)


def test_the_limited_end_is_a_column_of_each_interval():
    """The last lookup column says which end's slope the start limited (1 the start, 2 the
    end, 0 none), as the start's own slopes ``y'(0) = c_1`` and ``y'(1) = Σ j·c_j`` do."""
    from torcharc.arclength import interpolant

    n = 12
    y, _ = interpolant.gauss_legendre_np(n)
    y = torch.tensor(y, dtype=torch.float64)
    v = torch.stack([1e-3 + y ** 2, 1e-3 + (1 - y) ** 2, 1 + 0 * y, 0 * y])
    cols = interpolant.columns(v)
    assert cols.shape == (2 * n + 7, 4)
    assert cols[-1].tolist() == [1.0, 2.0, 0.0, 0.0]
    c = cols[2 * n + 1: 2 * n + 6]
    slope_end = sum((j + 1) * c[j] for j in range(5))
    assert bool((c[0, :1] >= 3).all()) and bool((slope_end[1:2] >= 3 - 1e-6).all())
    assert bool((c[0, 2:3] < 3).all()) and bool((slope_end[2:3] < 3 - 1e-6).all())


def test_a_query_at_an_end_of_its_interval_is_that_end():
    """x = 0 and x = 1 give y = 0 and y = 1 exactly, also where F(0) rounds below 0 next
    to a zero of the speed (Newton's step from there leaves [0, 1], and a bisection would
    have moved the query half way across its interval)."""
    from torcharc.arclength import interpolant

    n = 8
    y, _ = interpolant.gauss_legendre_np(n)
    v = torch.tensor(y, dtype=torch.float64).unsqueeze(0)            # speed ∝ y: F = y²
    cols = interpolant.columns(v)
    for shift in (-4e-16, 0.0, 4e-16):                # F(0) a few roundings below, at, above 0
        cs = [c.expand(3).contiguous() for c in cols.unbind(0)]
        cs[0] = cs[0] + shift
        x = torch.tensor([0.0, 0.25, 1.0], dtype=torch.float64)
        got = interpolant.invert(cs, x, n)
        assert got[0] == 0.0 and got[2] == 1.0, (shift, got.tolist())
        assert abs(float(got[1]) - 0.5) < 1e-12


def test_a_target_on_the_knot_of_a_turning_point_is_that_knot():
    """A NURBS spike out and back along a line (one control point off the origin), in a
    batch with two other cubic NURBS (a hypothesis find): its turning point, a zero of the
    speed, is the knot at t = 0.5 and half its length; u = 0.5 is t = 0.5 exactly with
    either node count, and t stays monotone."""
    spike = torch.zeros(7, 3, dtype=torch.float64)
    spike[3, 0] = 1.0
    tiny = torch.tensor([[-1.9647, -2.0127, -1.9647], [-1.9682, -1.9647, -1.9013],
                         [-1.9647, -1.9647, -2.0321], [-1.9647, -1.9623, -2.0276],
                         [-1.9469, -1.9647, -2.0116], [-2.1000, -2.0069, -1.9749],
                         [-1.9647, -1.9965, -1.9647]], dtype=torch.float64) * 1e-7
    other = torch.tensor([[.318, -.127, .318], [.318, -.127, .318], [.318, .318, -.321],
                          [.318, .377, .318], [0., .318, .318], [-1., .318, .251],
                          [.318, .035, .318]], dtype=torch.float64)
    weights = torch.tensor([1.0, 1.0, 8.0], dtype=torch.float64)[:, None].expand(3, 7)
    curve = torcharc.BSpline(torch.stack([tiny, other, spike]), weights=weights)
    u = torch.linspace(0, 1, 1001, dtype=torch.float64)
    for nodes in (8, 12):
        t = torcharc.invert(curve, u, normalized=True, method=methods.Table(nodes=nodes))
        assert float(t[2, 500]) == 0.5, (nodes, float(t[2, 500]))
        assert bool((t.diff() >= 0).all())
