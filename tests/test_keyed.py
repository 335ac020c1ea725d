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
