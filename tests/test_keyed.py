"""Distance-keyed values against NumPy interpolation; marker crossings against brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from torcharc import DistanceKeyed, Markers

F64 = torch.float64


# ---------------------------------------------------------------------------- keyed values
def test_linear_matches_numpy_interp():
    d = np.array([0.0, 2.0, 3.5, 9.0])
    v = np.array([1.0, -1.0, 4.0, 0.5])
    keyed = DistanceKeyed(torch.tensor(d), torch.tensor(v))
    s = np.linspace(-2, 12, 301)
    assert np.allclose(keyed(torch.tensor(s)).numpy(), np.interp(s, d, v), atol=1e-14)


def test_periodic_linear_matches_numpy_period():
    d = np.array([1.0, 2.0, 6.0])
    v = np.array([0.0, 3.0, 1.0])
    keyed = DistanceKeyed(torch.tensor(d), torch.tensor(v), period=8.0)
    s = np.linspace(-10, 30, 401)
    assert np.allclose(keyed(torch.tensor(s)).numpy(), np.interp(s, d, v, period=8.0),
                       atol=1e-13)


def test_step_holds_previous_key():
    keyed = DistanceKeyed(torch.tensor([0.0, 1.0, 4.0]), torch.tensor([5.0, 6.0, 7.0]),
                          interpolation="step")
    out = keyed(torch.tensor([-1.0, 0.0, 0.99, 1.0, 3.9, 4.0, 10.0]))
    assert torch.equal(out, torch.tensor([5.0, 5.0, 5.0, 6.0, 6.0, 7.0, 7.0]))


def test_cubic_interpolates_is_c1_and_exact_on_lines():
    d = torch.tensor([0.0, 1.0, 2.5, 4.0, 6.0], dtype=F64)
    v = torch.tensor([0.0, 2.0, 1.0, 3.0, 0.0], dtype=F64)
    keyed = DistanceKeyed(d, v, interpolation="cubic")
    assert torch.allclose(keyed(d), v, atol=1e-14)
    h = 1e-6
    for knot in d[1:-1]:
        left = (keyed(knot - h) - keyed(knot - 2 * h)) / h
        right = (keyed(knot + 2 * h) - keyed(knot + h)) / h
        assert abs(float(left - right)) < 1e-4
    line = DistanceKeyed(d, 3.0 * d - 1.0, interpolation="cubic")
    s = torch.linspace(0, 6, 61, dtype=F64)
    assert torch.allclose(line(s), 3.0 * s - 1.0, atol=1e-12)


def test_cubic_periodic_slopes_cross_the_seam():
    # samples of sin on a period of 2π: the periodic cubic is close to sin everywhere
    d = torch.linspace(0, 2 * math.pi, 25, dtype=F64)[:-1]
    keyed = DistanceKeyed(d, torch.sin(d), interpolation="cubic", period=2 * math.pi)
    s = torch.linspace(-1.0, 7.0, 161, dtype=F64)
    assert torch.allclose(keyed(s), torch.sin(s), atol=1e-3)


def test_vector_values_and_batched_keys():
    d = torch.tensor([[0.0, 10.0], [0.0, 4.0]], dtype=F64)
    colours = torch.tensor([[[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
                            [[0.0, 1.0, 0.0], [0.0, 1.0, 1.0]]], dtype=F64)
    keyed = DistanceKeyed(d, colours, value_dims=1)
    out = keyed(torch.tensor([5.0, 2.0], dtype=F64))
    assert out.shape == (2, 2, 3)
    assert torch.allclose(out[0, 0], torch.tensor([0.5, 0.0, 0.5], dtype=F64))
    assert torch.allclose(out[1, 1], torch.tensor([0.0, 1.0, 0.5], dtype=F64))
    assert keyed(torch.tensor(5.0, dtype=F64)).shape == (2, 3)


def test_gradient_flows_to_values():
    v = torch.tensor([0.0, 1.0, 4.0], dtype=F64, requires_grad=True)
    keyed = DistanceKeyed(torch.tensor([0.0, 1.0, 2.0], dtype=F64), v, interpolation="cubic")
    assert torch.autograd.gradcheck(
        lambda vals: DistanceKeyed(torch.tensor([0.0, 1.0, 2.0], dtype=F64), vals,
                                   interpolation="cubic")(torch.tensor([0.3, 1.7], dtype=F64)),
        (v,))
    assert keyed(torch.tensor([0.5], dtype=F64)).requires_grad


def test_keyed_errors():
    with pytest.raises(ValueError, match="strictly increasing"):
        DistanceKeyed([0.0, 0.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="keys but values has"):
        DistanceKeyed([0.0, 1.0], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"distances must lie in \[0, period\)"):
        DistanceKeyed([0.0, 5.0], [1.0, 2.0], period=5.0)
    with pytest.raises(ValueError, match="unknown interpolation 'spline'"):
        DistanceKeyed([0.0, 1.0], [1.0, 2.0], interpolation="spline")
    with pytest.raises(ValueError, match="cubic interpolation needs at least 2 keys"):
        DistanceKeyed([0.0], [1.0], interpolation="cubic")
    with pytest.raises(ValueError, match="period must be > 0"):
        DistanceKeyed([0.0, 1.0], [1.0, 2.0], period=-1.0)
    with pytest.raises(TypeError, match="value_dims must be a non-negative int"):
        DistanceKeyed([0.0, 1.0], [1.0, 2.0], value_dims=-1)


# ---------------------------------------------------------------------------- markers
def brute_crossings(a: float, b: float, m: float, period: float | None) -> int:
    """Count marker copies m + kP in the half-open interval between a and b, signed."""
    copies = [m] if period is None else [m + k * period for k in range(-20, 21)]
    if b >= a:
        return sum(1 for c in copies if a < c <= b)
    return -sum(1 for c in copies if b <= c < a)


@pytest.mark.parametrize("period", [None, 7.0])
def test_crossings_match_brute_force(period):
    rng = np.random.default_rng(0)
    marks = np.array([0.0, 1.5, 3.0, 6.5])
    s = np.concatenate([[0.0], np.cumsum(rng.uniform(-2.0, 4.0, size=60))])
    s[10] = s[9] = 3.0                                          # land exactly on a marker
    markers = Markers(torch.tensor(marks), period=period)
    got = markers.along(torch.tensor(s)).numpy()
    for f in range(len(s) - 1):
        for j, m in enumerate(marks):
            assert got[f, j] == brute_crossings(s[f], s[f + 1], m, period), (f, j)


def test_crossed_batched_followers():
    markers = Markers(torch.tensor([2.0, 5.0]), ["gate", "finish"])
    s_from = torch.tensor([[0.0, 1.0], [5.0, 4.0]])
    s_to = torch.tensor([[2.0, 6.0], [1.0, 4.5]])
    crossed = markers.crossed(s_from, s_to)
    assert crossed.shape == (2, 2, 2)
    assert crossed.tolist() == [[[True, False], [True, True]], [[True, False], [False, False]]]
    assert markers.crossings(s_from, s_to)[1, 0].tolist() == [-1, 0]   # backward over 2 only


def test_events_list():
    markers = Markers(torch.tensor([1.0, 3.0]), ["a", "b"], period=4.0)
    s = torch.tensor([[0.0, 2.0, 4.0, 5.5], [0.0, 0.5, 0.5, 0.0]])
    events = markers.events(s)
    assert [(e["frame"], e["batch"], e["name"], e["count"]) for e in events] == [
        (1, (0,), "a", 1), (2, (0,), "b", 1), (3, (0,), "a", 1)]


def test_marker_errors():
    with pytest.raises(ValueError, match="names has 1 entries but there are 2 markers"):
        Markers([1.0, 2.0], ["a"])
    with pytest.raises(TypeError, match="names must be strings"):
        Markers([1.0], [3])
    with pytest.raises(ValueError, match="M >= 1"):
        Markers(torch.zeros(0))
    with pytest.raises(ValueError, match="must be finite"):
        Markers([float("inf")])


# ---------------------------------------------------------------------------- shared 1-D helper
def _keys(rng, k: int, channels: int = 1):
    x = np.sort(rng.uniform(-3.0, 5.0, size=k))
    y = rng.normal(size=(k, channels))
    return x, y


def test_interp1d_linear_matches_numpy_interp_batched():
    from torcharc import _interp1d as interp1d

    rng = np.random.default_rng(3)
    keys = [_keys(rng, 7, 2) for _ in range(3)]
    x = torch.tensor(np.stack([k[0] for k in keys]))                  # (3, 7)
    y = torch.tensor(np.stack([k[1] for k in keys]))                  # (3, 7, 2)
    q = np.linspace(-5.0, 7.0, 121)                                    # beyond both ends
    out = interp1d.linear(x, y, torch.tensor(q))                       # (3, 121, 2)
    assert out.shape == (3, 121, 2)
    for b in range(3):
        for c in range(2):
            ref = np.interp(q, keys[b][0], keys[b][1][:, c])
            np.testing.assert_allclose(out[b, :, c].numpy(), ref, atol=1e-14)
    shared = interp1d.linear(x[0], y[0], torch.tensor(q))              # (121, 2), 1-D knots
    np.testing.assert_allclose(shared[:, 1].numpy(), np.interp(q, keys[0][0], keys[0][1][:, 1]),
                               atol=1e-14)


def test_interp1d_step_and_integral_against_numpy_and_scipy():
    from scipy.integrate import quad

    from torcharc import _interp1d as interp1d

    rng = np.random.default_rng(5)
    x, y = _keys(rng, 6)
    q = np.concatenate([np.linspace(-4.0, 6.0, 57), x])               # the knots themselves too
    step = interp1d.step(torch.tensor(x), torch.tensor(y), torch.tensor(q))[:, 0].numpy()
    ref = y[np.clip(np.searchsorted(x, q, side="right") - 1, 0, len(x) - 1), 0]
    np.testing.assert_array_equal(step, ref)
    area = interp1d.linear_integral(torch.tensor(x), torch.tensor(y), torch.tensor(q))[:, 0]
    f = lambda t: np.interp(t, x, y[:, 0])                             # noqa: E731
    expected = [quad(f, x[0], min(max(t, x[0]), x[-1]), points=x[1:-1], limit=200)[0] for t in q]
    np.testing.assert_allclose(area.numpy(), expected, atol=1e-12)


def test_interp1d_hermite_matches_scipy():
    from scipy.interpolate import CubicHermiteSpline, PchipInterpolator

    from torcharc import _interp1d as interp1d

    rng = np.random.default_rng(7)
    x, y = _keys(rng, 9)
    xt, yt = torch.tensor(x), torch.tensor(y)
    q = np.linspace(x[0], x[-1], 301)
    qt = torch.tensor(q)
    m = interp1d.pchip_slopes(xt, yt)
    ref = PchipInterpolator(x, y[:, 0])
    np.testing.assert_allclose(interp1d.hermite(xt, yt, m, qt)[:, 0].numpy(), ref(q), atol=1e-12)
    np.testing.assert_allclose(interp1d.hermite(xt, yt, m, qt, derivative=True)[:, 0].numpy(),
                               ref(q, 1), atol=1e-10)
    cr = interp1d.central_slopes(xt, yt)[:, 0].numpy()
    prev, nxt = np.r_[0, np.arange(8)], np.r_[np.arange(1, 9), 8]
    np.testing.assert_allclose(cr, (y[nxt, 0] - y[prev, 0]) / (x[nxt] - x[prev]), atol=1e-14)
    spline = CubicHermiteSpline(x, y[:, 0], cr)
    out = interp1d.hermite(xt, yt, torch.tensor(cr)[:, None], qt)[:, 0].numpy()
    np.testing.assert_allclose(out, spline(q), atol=1e-12)


def test_interp1d_promotes_dtypes_and_is_differentiable():
    from torcharc import _interp1d as interp1d

    x = torch.tensor([0.0, 1.0, 3.0])                                   # float32 knots
    y = torch.tensor([[0.0], [2.0], [1.0]], dtype=F64, requires_grad=True)
    q = torch.tensor([0.5, 2.0], dtype=F64, requires_grad=True)
    assert interp1d.linear(x, y, q).dtype == F64
    assert torch.autograd.gradcheck(
        lambda y, q: interp1d.hermite(x.double(), y, interp1d.pchip_slopes(x.double(), y), q),
        (y, q))
