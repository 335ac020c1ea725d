"""Frames along a path against closed forms (helix, circle, plane) and SciPy rotations."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from torcharc import Bezier, CatmullRom, Circle, Helix
from torcharc.geometry import (
    Frame,
    curvature,
    frenet_frame,
    look_along,
    matrix_to_quaternion,
    quaternion_continuity,
    quaternion_to_matrix,
    rotation_minimizing_frame,
    torsion,
    unit_tangent,
    up_frame,
)

F64 = torch.float64


def helix():
    return Helix(torch.tensor([1.0, 2.0], dtype=F64), torch.tensor([0.5, 3.0], dtype=F64),
                 torch.tensor(2.0, dtype=F64))


def closed_knot():
    gen = torch.Generator().manual_seed(3)
    return CatmullRom(torch.randn(6, 3, generator=gen, dtype=F64), closed=True)


def signed_angle(a, b, axis):
    """Angle turning ``a`` onto ``b`` about ``axis`` (all unit, ``a, b ⊥ axis``)."""
    return torch.atan2((torch.linalg.cross(a, b) * axis).sum(-1), (a * b).sum(-1))


def angle(a, b):
    return torch.atan2(torch.linalg.cross(a, b).norm(dim=-1), (a * b).sum(-1))


# ---------------------------------------------------------------------------- differential
def test_helix_curvature_torsion_closed_form():
    h = helix()
    t = torch.linspace(0, 1, 17, dtype=F64)
    kappa, tau = h.curvature_torsion()
    assert torch.allclose(curvature(h, t), kappa[:, None].expand(2, 17), rtol=1e-12)
    assert torch.allclose(torsion(h, t), tau[:, None].expand(2, 17), rtol=1e-12)


def test_helix_frenet_frame_closed_form():
    h = helix()
    t = torch.linspace(0, 1, 9, dtype=F64)
    ff = frenet_frame(h, t)
    theta = 2 * math.pi * 2.0 * t
    normal = torch.stack([-torch.cos(theta), -torch.sin(theta), torch.zeros_like(theta)], -1)
    assert torch.allclose(ff.normal, normal.expand(2, 9, 3), atol=1e-12)
    assert torch.allclose(ff.binormal, torch.linalg.cross(ff.tangent, ff.normal), atol=1e-12)
    assert bool(ff.defined.all())
    m = ff.frame().matrix()
    eye = torch.eye(3, dtype=F64)
    assert torch.allclose(m.transpose(-1, -2) @ m, eye.expand_as(m), atol=1e-12)


def test_circle_signed_curvature():
    t = torch.linspace(0, 1, 5, dtype=F64)
    ccw = Circle(torch.tensor(2.0, dtype=F64))
    assert torch.allclose(curvature(ccw, t, signed=True), torch.full((5,), 0.5, dtype=F64))
    from torcharc import Arc
    cw = Arc(torch.tensor(2.0, dtype=F64), sweep=-math.pi)
    assert torch.allclose(curvature(cw, t, signed=True), torch.full((5,), -0.5, dtype=F64))
    assert torch.allclose(curvature(cw, t), torch.full((5,), 0.5, dtype=F64))


def test_straight_line_frenet_undefined_and_zero_torsion():
    line = Bezier(torch.tensor([[0.0, 0, 0], [1, 1, 0], [2, 2, 0]], dtype=F64))
    ff = frenet_frame(line, torch.linspace(0, 1, 5, dtype=F64))
    assert not bool(ff.defined.any())
    assert torch.all(ff.curvature.abs() < 1e-12) and torch.all(ff.torsion == 0)
    planar = Bezier(torch.tensor([[0.0, 0, 0], [1, 2, 0], [3, -1, 0], [4, 0, 0]], dtype=F64))
    assert torch.allclose(torsion(planar, torch.linspace(0, 1, 7, dtype=F64)),
                          torch.zeros(7, dtype=F64), atol=1e-12)


def test_curvature_gradcheck():
    ctrl = torch.tensor([[0.0, 0, 0], [1, 2, 0.5], [3, -1, 1], [4, 0, 0]], dtype=F64,
                        requires_grad=True)
    t = torch.tensor([0.2, 0.7], dtype=F64)
    assert torch.autograd.gradcheck(lambda c: curvature(Bezier(c), t), (ctrl,))


# ---------------------------------------------------------------------------- RMF
def test_rmf_planar_curve_is_plane_normal_frame():
    ctrl = torch.tensor([[0.0, 0, 0], [1, 3, 0], [3, -2, 0], [5, 1, 0], [6, 0, 0]], dtype=F64)
    curve = Bezier(ctrl)
    t = torch.linspace(0, 1, 50, dtype=F64)
    fr = rotation_minimizing_frame(curve, t, up=(0.0, 0.0, 1.0))
    T = unit_tangent(curve, t)
    assert torch.allclose(fr.normal, torch.tensor([0.0, 0, 1], dtype=F64).expand(50, 3),
                          atol=1e-12)
    in_plane = torch.stack([T[:, 1], -T[:, 0], torch.zeros(50, dtype=F64)], -1)  # -J·T
    assert torch.allclose(fr.binormal, in_plane, atol=1e-12)


def test_rmf_helix_closed_form_twist():
    """On a helix the RMF turns against the Frenet frame at the rate -torsion (per length)."""
    h = helix()
    t = torch.linspace(0, 1, 41, dtype=F64)
    fr = rotation_minimizing_frame(h, t)
    ff = frenet_frame(h, t)
    phi = torch.atan2((torch.linalg.cross(ff.normal, fr.normal) * ff.tangent).sum(-1),
                      (ff.normal * fr.normal).sum(-1))
    _, tau = h.curvature_torsion()
    s = h.exact_length()[:, None] * t
    expected = phi[:, :1] - tau[:, None] * s
    diff = torch.remainder(phi - expected + math.pi, 2 * math.pi) - math.pi
    assert diff.abs().max() < 1e-7


def test_rmf_has_no_twist_about_the_tangent():
    gen = torch.Generator().manual_seed(0)
    curve = CatmullRom(torch.randn(2, 5, 3, generator=gen, dtype=F64))
    t = torch.linspace(0.01, 0.99, 300, dtype=F64)
    h = 1e-5
    fr = rotation_minimizing_frame(curve, t)
    dn = (rotation_minimizing_frame(curve, t + h).normal
          - rotation_minimizing_frame(curve, t - h).normal) / (2 * h)
    twist = (dn * fr.binormal).sum(-1)                      # 0 for a rotation-minimising frame
    scale = dn.norm(dim=-1).max()
    assert twist.abs().max() < 1e-5 * scale


def test_rmf_continuous_across_segment_joints():
    gen = torch.Generator().manual_seed(1)
    curve = CatmullRom(torch.randn(6, 3, generator=gen, dtype=F64), alpha=0.0)
    t = torch.linspace(0, 1, 2001, dtype=F64)
    fr = rotation_minimizing_frame(curve, t)
    turn_n = angle(fr.normal[:-1], fr.normal[1:])
    turn_t = angle(fr.tangent[:-1], fr.tangent[1:])
    assert bool((turn_n <= turn_t + 1e-6).all())           # normals turn no more than tangents
    assert turn_n.max() < 0.05


def test_rmf_query_order_and_shapes():
    curve = closed_knot()
    t = torch.rand(37, generator=torch.Generator().manual_seed(5), dtype=F64)
    fr = rotation_minimizing_frame(curve, t)
    perm = torch.randperm(37, generator=torch.Generator().manual_seed(6))
    fr2 = rotation_minimizing_frame(curve, t[perm])
    assert torch.allclose(fr.normal[perm], fr2.normal, atol=1e-13)
    one = rotation_minimizing_frame(curve, t[3].item())
    assert one.normal.shape == (3,)
    assert torch.allclose(one.normal, fr.normal[3], atol=1e-12)


def test_rmf_closes_on_closed_curve_after_twist_correction():
    curve = closed_knot()
    ends = torch.tensor([0.0, 1.0], dtype=F64)
    raw = rotation_minimizing_frame(curve, ends, closed=False)
    mismatch = abs(float(signed_angle(raw.normal[1], raw.normal[0], raw.tangent[0])))
    assert mismatch > 0.1                                   # the plain RMF does not close
    fixed = rotation_minimizing_frame(curve, ends)          # closed=curve.closed=True
    assert torch.allclose(fixed.normal[0], fixed.normal[1], atol=1e-10)
    assert torch.allclose(fixed.normal[0], raw.normal[0], atol=1e-12)  # start unchanged


def test_rmf_up_vector_and_roll():
    h = Helix(1.0, 1.0, 1.0).double()
    up = torch.tensor([0.0, 0.0, 1.0], dtype=F64)
    fr = rotation_minimizing_frame(h, torch.tensor([0.0], dtype=F64), up=up)
    T0 = unit_tangent(h, torch.tensor([0.0], dtype=F64))
    expected = up - (up @ T0[0]) * T0[0]
    assert torch.allclose(fr.normal[0], expected / expected.norm(), atol=1e-12)
    t = torch.linspace(0, 1, 11, dtype=F64)
    roll = torch.linspace(0, 2, 11, dtype=F64)
    plain = rotation_minimizing_frame(h, t, up=up)
    rolled = rotation_minimizing_frame(h, t, up=up, roll=roll)
    got = signed_angle(plain.normal, rolled.normal, plain.tangent)
    assert torch.allclose(got, roll, atol=1e-12)


def test_rmf_float32_batched():
    curve = CatmullRom(torch.randn(4, 5, 3))
    fr = rotation_minimizing_frame(curve, torch.linspace(0, 1, 20))
    assert fr.normal.dtype == torch.float32 and fr.normal.shape == (4, 20, 3)
    assert torch.allclose(fr.normal.norm(dim=-1), torch.ones(4, 20), atol=1e-5)
    assert (fr.normal * fr.tangent).sum(-1).abs().max() < 1e-5


def test_rmf_errors():
    planar = Bezier(torch.tensor([[0.0, 0.0], [1.0, 1.0]]))
    with pytest.raises(ValueError, match="needs a curve in 3D"):
        rotation_minimizing_frame(planar, torch.tensor([0.5]))
    h = Helix()
    with pytest.raises(ValueError, match="up must have shape"):
        rotation_minimizing_frame(h, torch.tensor([0.5]), up=(0.0, 1.0))
    with pytest.raises(ValueError, match="non-zero"):
        rotation_minimizing_frame(h, torch.tensor([0.5]), up=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="samples must be >= 1"):
        rotation_minimizing_frame(h, torch.tensor([0.5]), samples=0)
    with pytest.raises(TypeError, match="curve must be a torcharc Curve"):
        rotation_minimizing_frame("helix", torch.tensor([0.5]))
    with pytest.raises(ValueError, match="signed curvature needs a planar"):
        curvature(h, torch.tensor([0.5]), signed=True)
    with pytest.raises(ValueError, match="roll must be a number or broadcast"):
        rotation_minimizing_frame(h, torch.tensor([0.5, 0.6]), roll=torch.zeros(3))


# ---------------------------------------------------------------------------- rotations
def test_quaternions_match_scipy():
    rot = Rotation.random(200, random_state=0)
    mats = torch.tensor(rot.as_matrix())
    q = matrix_to_quaternion(mats)
    ref = torch.tensor(rot.as_quat())                       # (x, y, z, w), scalar last
    sign = torch.sign((q * ref).sum(-1, keepdim=True))
    assert torch.allclose(q, sign * ref, atol=1e-12)
    assert torch.allclose(quaternion_to_matrix(ref), mats, atol=1e-12)
    # the hard cases: rotations by π (w = 0) about each axis
    for axis in np.eye(3):
        r = Rotation.from_rotvec(math.pi * axis)
        qq = matrix_to_quaternion(torch.tensor(r.as_matrix()))
        assert torch.allclose(quaternion_to_matrix(qq), torch.tensor(r.as_matrix()), atol=1e-12)


def test_frame_quaternions_unit_and_continuous():
    curve = closed_knot()
    t = torch.linspace(0, 1, 400, dtype=F64)
    fr = rotation_minimizing_frame(curve, t)
    q = fr.quaternion()
    assert torch.allclose(q.norm(dim=-1), torch.ones(400, dtype=F64), atol=1e-12)
    assert bool(((q[1:] * q[:-1]).sum(-1) > 0.9).all())      # no sign flips, small steps
    assert torch.allclose(quaternion_to_matrix(q), fr.matrix(), atol=1e-10)


def test_quaternion_continuity_removes_flips():
    rot = Rotation.from_rotvec(np.linspace(0, 3, 50)[:, None] * np.array([[0.0, 0.6, 0.8]]))
    q = torch.tensor(rot.as_quat())
    flips = torch.tensor(np.random.default_rng(0).choice([-1.0, 1.0], size=(50, 1)))
    fixed = quaternion_continuity(q * flips)
    assert torch.allclose(fixed, q * flips[0], atol=1e-15)


def test_look_along_camera_convention():
    forward = torch.tensor([[1.0, 2.0, 0.5], [0.0, 0.0, -3.0]], dtype=F64)
    up = torch.tensor([0.0, 0.0, 1.0], dtype=F64)
    R = look_along(forward, torch.tensor([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]], dtype=F64))
    eye = torch.eye(3, dtype=F64)
    assert torch.allclose(R.transpose(-1, -2) @ R, eye.expand_as(R), atol=1e-12)
    assert torch.allclose(torch.linalg.det(R), torch.ones(2, dtype=F64))
    minus_z = R @ torch.tensor([0.0, 0.0, -1.0], dtype=F64)
    assert torch.allclose(minus_z, forward / forward.norm(dim=-1, keepdim=True), atol=1e-12)
    assert float((R[0] @ torch.tensor([0.0, 1.0, 0.0], dtype=F64)) @ up) > 0
    with pytest.raises(ValueError, match="must end in 3 coordinates"):
        look_along(torch.ones(4, 2), up)


def test_up_frame_is_level():
    h = Helix(2.0, 1.0, 1.0).double()
    t = torch.linspace(0, 1, 9, dtype=F64)
    fr = up_frame(h, t)
    z = torch.tensor([0.0, 0.0, 1.0], dtype=F64)
    assert torch.allclose(fr.binormal[..., 2], torch.zeros(9, dtype=F64), atol=1e-12)  # level
    assert bool(((fr.normal @ z) > 0).all())
    det = torch.linalg.det(torch.stack([z.expand(9, 3), fr.tangent, fr.normal], -2))
    assert torch.allclose(det, torch.zeros(9, dtype=F64), atol=1e-12)     # in span(up, T)


def test_frame_rolled_and_matrix_errors():
    fr = Frame(torch.tensor([[1.0, 0, 0]]), torch.tensor([[0.0, 1, 0]]),
               torch.tensor([[0.0, 0, 1]]))
    r = fr.rolled(math.pi / 2)
    assert torch.allclose(r.normal, torch.tensor([[0.0, 0, 1]]), atol=1e-7)
    assert torch.allclose(r.binormal, torch.tensor([[0.0, -1, 0]]), atol=1e-7)
    with pytest.raises(ValueError, match=r"matrix must have shape \(\.\.\., 3, 3\)"):
        matrix_to_quaternion(torch.eye(4))
    with pytest.raises(ValueError, match="quaternion must have shape"):
        quaternion_to_matrix(torch.ones(3))


def test_rmf_gradcheck():
    ctrl = torch.tensor([[0.0, 0, 0], [1, 2, 0.5], [3, -1, 1], [4, 0, 0]], dtype=F64,
                        requires_grad=True)
    t = torch.tensor([0.1, 0.45, 0.9], dtype=F64)
    assert torch.autograd.gradcheck(
        lambda c: rotation_minimizing_frame(Bezier(c), t, samples=4).normal, (ctrl,))
