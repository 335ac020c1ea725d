"""The gauss table's lookup gradient computed directly (`torcharc.arclength.implicit`)
against the two differentiable Newton steps it stands for and against finite differences:
rectangular batches with and without packed series, ragged batches, gradients in the
distances, double backward."""

from __future__ import annotations

import contextlib

import pytest
import torch
from torch.autograd import gradcheck, gradgradcheck

import torcharc
from torcharc.arclength import implicit

F64 = torch.float64


def _splines(seed: int, batch: int, segments: int = 4) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(batch, 3 * segments + 1, 2, generator=g, dtype=F64).cumsum(-2)


@contextlib.contextmanager
def _through_newton_steps(monkeypatch):
    """Within the block every lookup attaches its gradient through the two Newton steps
    themselves (as under torch.compile)."""
    with monkeypatch.context() as m:
        m.setattr(torcharc.arclength.table, "attach", implicit.newton_expression)
        yield


def _gradients(points: torch.Tensor, distances: torch.Tensor, weights: torch.Tensor):
    points = points.clone().requires_grad_(True)
    distances = distances.clone().requires_grad_(True)
    curve = torcharc.BezierSpline(points)
    t = torcharc.invert(curve, distances)
    return torch.autograd.grad((t * weights).sum(), (points, distances))


@pytest.mark.parametrize("packed", [False, True])
def test_direct_gradient_equals_the_newton_steps(packed, monkeypatch):
    """Gradients in the control points and the distances, with the series per slot and
    packed (a batch whose narrow curves leave most slots free), equal to those of the two
    Newton steps to rounding."""
    points = _splines(3, 6, 1)
    if packed:
        # One near-cusp curve widens the table: the others' slots are mostly free.
        points[0] = torch.tensor([[0, 0], [1, 1e-3], [-1, 1e-3], [0, 1e-6]], dtype=F64)
    L = torcharc.arc_length(torcharc.BezierSpline(points))
    u = torch.linspace(0, 1, 37, dtype=F64)
    distances = (u * L.unsqueeze(-1)).clone()
    weights = torch.randn(distances.shape, dtype=F64, generator=torch.Generator().manual_seed(1))
    table = torcharc.ArcLengthTable(torcharc.BezierSpline(points))
    assert (table.column_of_slot is not None) == packed
    direct = _gradients(points, distances, weights)
    with _through_newton_steps(monkeypatch):
        steps = _gradients(points, distances, weights)
    # (Next to the near-cusp the steps take the series' slope at t1, a rounding away from
    # t, where it changes by S''/S'·δt relative: 2e-10 there, measured.)
    rtol = 1e-9 if packed else 1e-12
    for a, b in zip(direct, steps, strict=True):
        torch.testing.assert_close(a, b, rtol=rtol, atol=rtol * float(b.abs().max()))


def test_ragged_gradient_equals_the_newton_steps(monkeypatch):
    """A ragged batch of closed quadratic contours (a font's shape: buckets of like
    difficulty): the gradient of its constant-speed points equals the Newton steps'."""
    g = torch.Generator().manual_seed(8)
    contours = [torch.randn(2 * n, 2, generator=g, dtype=F64) for n in (3, 7, 12, 4)]
    weights = torch.randn(len(contours), 25, 2, generator=g, dtype=F64)

    def gradient():
        leaves = [c.clone().requires_grad_(True) for c in contours]
        curve = torcharc.BezierSpline.ragged(leaves, degree=2, closed=True)
        points = torcharc.sample_constant_speed(curve, 25).points
        return torch.autograd.grad((points * weights).sum(), leaves)

    direct = gradient()
    with _through_newton_steps(monkeypatch):
        steps = gradient()
    for a, b in zip(direct, steps, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-11, atol=1e-12 * float(b.abs().max()))


def test_ragged_gradients_equal_each_curve_alone():
    """A ragged batch's lookup gradient (its buckets' tables) is each curve's own."""
    curves = [_splines(s, 1, segments)[0] for s, segments in ((4, 2), (5, 6), (6, 3))]
    u = torch.linspace(0, 1, 19, dtype=F64)
    leaves = [c.clone().requires_grad_(True) for c in curves]
    ragged = torcharc.BezierSpline.ragged(leaves)
    t = torcharc.sample_constant_speed(ragged, 19).t
    together = torch.autograd.grad(t.sum(), leaves)
    for c, g in zip(curves, together, strict=True):
        leaf = c.clone().requires_grad_(True)
        (alone,) = torch.autograd.grad(
            torcharc.invert(torcharc.BezierSpline(leaf), u, normalized=True).sum(), leaf)
        torch.testing.assert_close(g, alone, rtol=1e-12, atol=1e-13)


def test_gradcheck_and_gradgradcheck_through_the_lookup():
    """Finite differences of t in the control points and the distances (first and second
    derivatives: the backward pass with a graph of its own takes the Newton steps)."""
    points = _splines(7, 2, 2)
    L = torcharc.arc_length(torcharc.BezierSpline(points))
    distances = torch.tensor([0.2, 0.55, 0.9], dtype=F64) * L.unsqueeze(-1)

    def f(p, s):
        return torcharc.invert(torcharc.BezierSpline(p), s)

    inputs = (points.clone().requires_grad_(True), distances.clone().requires_grad_(True))
    assert gradcheck(f, inputs, eps=1e-6, atol=1e-7, rtol=1e-5)
    assert gradgradcheck(f, inputs, eps=1e-6, atol=1e-6, rtol=1e-4)


@pytest.mark.parametrize("packed", [False, True])
def test_vectorized_jacobian_equals_the_loop(packed):
    """``jacobian(..., vectorize=True)`` runs the backward pass under vmap (batched
    gradients): the same Jacobian as one backward pass per output, series per slot and
    packed."""
    from torch.autograd.functional import jacobian

    points = _splines(9, 4, 1)
    if packed:
        points[0] = torch.tensor([[0, 0], [1, 1e-3], [-1, 1e-3], [0, 1e-6]], dtype=F64)
    assert (torcharc.ArcLengthTable(torcharc.BezierSpline(points)).column_of_slot
            is not None) == packed

    def f(p):
        return torcharc.sample_constant_speed(torcharc.BezierSpline(p), 7).t

    torch.testing.assert_close(jacobian(f, points, vectorize=True), jacobian(f, points),
                               rtol=1e-12, atol=1e-12)


def test_torch_func_transforms_take_the_newton_steps():
    """torch.func's grad, jacrev and jacrev of grad through the lookup (their backward
    passes build graphs of their own under the transform): the same gradient as plain
    autograd and the same Hessian as autograd's double backward."""
    from torch.autograd.functional import hessian

    points = _splines(10, 1, 2)[0]
    u = torch.linspace(0, 1, 11, dtype=F64)

    def t_of(p):
        return torcharc.invert(torcharc.BezierSpline(p), u, normalized=True)

    def f(p):
        return (t_of(p) * torch.linspace(1, 2, 11, dtype=F64)).sum()

    leaf = points.clone().requires_grad_(True)
    (plain,) = torch.autograd.grad(f(leaf), leaf)
    # (The plain backward takes the lookup as converged, the steps differentiate what is
    # left of its residual, at most tol/100 of L: the two agree to a few 1e-12.)
    torch.testing.assert_close(torch.func.grad(f)(points), plain, rtol=2e-11, atol=1e-13)
    jacobian = torch.func.jacrev(t_of)(points)
    torch.testing.assert_close(jacobian[3], torch.autograd.grad(
        t_of(leaf)[3], leaf)[0], rtol=2e-11, atol=1e-13)
    torch.testing.assert_close(torch.func.jacrev(torch.func.grad(f))(points),
                               hessian(f, points), rtol=1e-10, atol=1e-12)
