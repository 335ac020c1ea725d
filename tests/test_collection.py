"""`sample_collection`: n points over a whole batch of curves at one spacing.

Checked against closed forms: polylines (lengths and arc-length positions by numpy, segment
by segment) and circles (positions by angle), regular and ragged batches, closed and open.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import torcharc
from torcharc.arclength.table import default_table_tol

F64 = torch.float64


def square(side: float, origin=(0.0, 0.0)) -> torch.Tensor:
    """A closed square polyline (last point = first), perimeter ``4 * side``."""
    x, y = origin
    return torch.tensor([[x, y], [x + side, y], [x + side, y + side], [x, y + side], [x, y]],
                        dtype=F64)


def polyline_s(vertices: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Arc length of each of ``points`` along the polyline ``vertices`` (numpy, exact): the
    nearest segment's start distance plus the distance along it."""
    seg = np.diff(vertices, axis=0)
    seg_len = np.linalg.norm(seg, axis=-1)
    start = np.concatenate([[0.0], np.cumsum(seg_len)])[:-1]
    rel = points[:, None, :] - vertices[None, :-1, :]                        # (N, S, D)
    along = np.clip((rel * seg).sum(-1) / np.maximum(seg_len, 1e-300) ** 2, 0.0, 1.0)
    foot = vertices[None, :-1] + along[..., None] * seg[None]
    dist = np.linalg.norm(points[:, None, :] - foot, axis=-1)
    best = dist.argmin(-1)
    assert dist[np.arange(len(points)), best].max() < 1e-9                 # on the polyline
    return start[best] + along[np.arange(len(points)), best] * seg_len[best]


def test_counts_follow_the_lengths_and_add_up():
    # Closed squares of perimeters 4, 8 and 12: 24 points at spacing 1 exactly.
    curves = torcharc.Polyline(torch.stack([square(1), square(2), square(3)]))
    samples = torcharc.sample_collection(curves, 24)
    assert samples.offsets.tolist() == [0, 4, 12, 24]
    assert samples.points.shape == (24, 2) and samples.t.shape == (24,)
    for b, (points, _) in enumerate(samples.split()):
        side = b + 1.0
        s = polyline_s(square(side).numpy(), points.numpy())
        # one point per unit of length, from the start; the end (= start) is not repeated
        np.testing.assert_allclose(s, np.arange(4 * side), atol=1e-9)


def test_one_spacing_for_all_curves_of_a_ragged_batch():
    """A closed square (4), an open L (6) and a long closed rectangle (14): the spacings
    agree to the rounding of the counts, and within each curve to the table's accuracy."""
    rectangle = torch.tensor([[0.0, 0], [5, 0], [5, 2], [0, 2], [0, 0]], dtype=F64)
    open_l = torch.tensor([[0.0, 0], [3, 0], [3, 3]], dtype=F64)
    shapes = [square(1), open_l, rectangle]
    lengths = np.array([4.0, 6.0, 14.0])
    curves = torcharc.Polyline.ragged(shapes)
    n = 50
    samples = torcharc.sample_collection(curves, n)
    counts = samples.offsets.diff().numpy()
    assert counts.sum() == n and samples.points.shape == (n, 2)
    closed = np.array([True, False, True])
    intervals = counts - ~closed                  # an open curve has one point more
    quota = lengths * (n - (~closed).sum()) / lengths.sum()
    assert np.all(np.abs(intervals - quota) < 1)  # largest remainders: within one of the share
    h = lengths.sum() / intervals.sum()
    tol = 10 * default_table_tol(F64)
    for (points, _), vertices, L, k, loop in zip(samples.split(), shapes, lengths, intervals,
                                                 closed, strict=True):
        s = polyline_s(vertices.numpy(), points.numpy())
        np.testing.assert_allclose(s, np.arange(len(s)) * L / k, atol=tol * L)
        assert abs(L / k - h) <= h / k + 1e-12             # one spacing, to the rounding
        if loop:                                           # the closing gap is a spacing too
            assert L - s[-1] == pytest.approx(L / k, abs=tol * L)
        else:                                              # both ends of an open curve
            assert s[0] == pytest.approx(0.0, abs=1e-12) and s[-1] == pytest.approx(L)


def test_circles_closed_form():
    radii = torch.tensor([1.0, 2.0, 0.5], dtype=F64)
    circles = torcharc.Circle(radius=radii)
    n = 70                                    # lengths 2π(1, 2, 0.5): 20, 40, 10 points
    samples = torcharc.sample_collection(circles, n)
    assert samples.offsets.diff().tolist() == [20, 40, 10]
    for (points, _), r in zip(samples.split(), radii.tolist(), strict=True):
        k = len(points)
        angle = torch.atan2(points[:, 1], points[:, 0]).remainder(2 * math.pi)
        expected = torch.arange(k, dtype=F64) * (2 * math.pi / k)
        torch.testing.assert_close(angle, expected, atol=1e-9, rtol=0)
        torch.testing.assert_close(points.norm(dim=-1), torch.full((k,), r, dtype=F64))


def test_batch_dimensions_are_taken_row_major():
    radii = torch.tensor([[1.0, 2.0], [3.0, 4.0]], dtype=F64)
    circles = torcharc.Circle(radius=radii)
    samples = torcharc.sample_collection(circles, 100)
    assert samples.offsets.diff().tolist() == [10, 20, 30, 40]
    flat = torcharc.sample_collection(torcharc.Circle(radius=radii.reshape(4)), 100)
    torch.testing.assert_close(samples.points, flat.points)


def test_a_single_open_curve_is_sampled_end_to_end():
    line = torcharc.Bezier(torch.tensor([[0.0, 0.0], [1.0, 0.0], [4.0, 0.0]], dtype=F64))
    samples = torcharc.sample_collection(line, 9)
    assert samples.offsets.tolist() == [0, 9]
    torch.testing.assert_close(samples.points[:, 0], torch.linspace(0, 4, 9, dtype=F64),
                               atol=1e-9, rtol=0)
    assert samples.t[0] == 0 and samples.t[-1] == 1


def test_every_curve_gets_at_least_one_interval():
    # A tiny square next to a long one: its share (0.004 of 101 intervals) rounds to 0.
    curves = torcharc.Polyline(torch.stack([square(1e-3), square(1.0)]))
    samples = torcharc.sample_collection(curves, 101)
    assert samples.offsets.diff().tolist() == [1, 100]


def test_closed_flags_can_be_given():
    curves = torcharc.Polyline(torch.stack([square(1), square(2)]))
    both_open = torcharc.sample_collection(curves, 14, closed=False)
    assert both_open.offsets.diff().tolist() == [5, 9]       # 4 + 1 and 8 + 1: ends repeat
    mixed = torcharc.sample_collection(curves, 13, closed=torch.tensor([True, False]))
    assert mixed.offsets.diff().tolist() == [4, 9]


def test_dtype_device_and_gradients():
    control = torch.tensor([[[0.0, 0.0], [1.0, 2.0], [3.0, 0.0]],
                            [[0.0, 0.0], [0.5, 0.5], [1.0, 0.0]]], requires_grad=True)
    curves = torcharc.Bezier(control)
    samples = torcharc.sample_collection(curves, 16)
    assert samples.points.dtype == torch.float32 and samples.t.dtype == torch.float32
    assert samples.offsets.dtype == torch.int64
    samples.points.sum().backward()
    assert control.grad is not None and torch.isfinite(control.grad).all()


def test_the_methods_agree():
    curves = torcharc.Polyline.ragged([square(1), torch.tensor([[0.0, 0], [3, 0], [3, 3]],
                                                               dtype=F64)])
    table = torcharc.sample_collection(curves, 20)
    newton = torcharc.sample_collection(curves, 20, method="newton")
    assert table.offsets.tolist() == newton.offsets.tolist()
    torch.testing.assert_close(table.points, newton.points, atol=1e-9, rtol=0)


def test_bad_input():
    curves = torcharc.Polyline(torch.stack([square(1), square(2)]))
    with pytest.raises(ValueError, match="n must be at least 2"):
        torcharc.sample_collection(curves, 1)
    with pytest.raises(ValueError, match=r"n must be at least 4 .*\(2 open"):
        torcharc.sample_collection(curves, 3, closed=False)
    with pytest.raises(TypeError, match="n must be an int"):
        torcharc.sample_collection(curves, 10.0)
    with pytest.raises(TypeError, match="curve must be a torcharc.Curve"):
        torcharc.sample_collection(torch.zeros(3, 2), 10)
    with pytest.raises(ValueError, match=r"closed must be None, a bool or \(2,\) bools"):
        torcharc.sample_collection(curves, 10, closed=[True, False, True])
    with pytest.raises(ValueError, match="empty batch"):
        torcharc.sample_collection(torcharc.Bezier(torch.zeros(0, 3, 2)), 10)


def test_an_open_half_precision_curve_keeps_its_end_point():
    # The closed-curve test uses float32's eps for a float16 curve (float16's would call a
    # gap of the whole length "closed").
    hook = torcharc.Polyline(torch.tensor([[0.0, 0], [1, 0], [1, 1], [0.5, 1]]).half())
    samples = torcharc.sample_collection(hook, 6)
    assert samples.offsets.tolist() == [0, 6]
    torch.testing.assert_close(samples.points[-1].float(), torch.tensor([0.5, 1.0]))


def test_half_precision_curves_answer_in_their_dtype():
    circles = torcharc.Circle(radius=torch.tensor([1.0, 2.0])).to(torch.float16)
    samples = torcharc.sample_collection(circles, 30)
    assert samples.points.dtype == torch.float16 and samples.offsets.tolist() == [0, 10, 30]
    radii = samples.points.float().norm(dim=-1)
    torch.testing.assert_close(radii, torch.tensor([1.0] * 10 + [2.0] * 20), atol=4e-3, rtol=0)


def test_the_curve_is_checked_once(monkeypatch):
    """One preparation step: the lengths and the inversion run on the prepared curve, not
    through the public entry points (which would check the curve again each)."""
    import torcharc.entry

    calls = []
    check = torcharc.entry.check_curve
    monkeypatch.setattr(torcharc.entry, "check_curve", lambda c: calls.append(c) or check(c))
    squares = torch.tensor([[0.0, 0.0], [1, 0], [1, 1], [0, 1], [0, 0]], dtype=torch.float64)
    curves = torcharc.Polyline(torch.stack([squares, 2 * squares]))
    samples = torcharc.sample_collection(curves, 12)
    assert samples.offsets.tolist() == [0, 4, 12] and len(calls) == 1
