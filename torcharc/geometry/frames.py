"""Frames along a path: tangent, curvature, torsion, Frenet and rotation-minimising frames.

Orientations are returned as orthonormal frames ``(tangent, normal, binormal)`` with
``binormal = tangent × normal`` (right-handed), as rotation matrices whose columns are
those three vectors, or as unit quaternions (see ``torcharc.geometry.rotations``).

The rotation-minimising frame (RMF) is computed by the double-reflection method of Wang,
Jüttler, Zheng and Liu, "Computation of rotation minimizing frames", ACM TOG 27(1), 2008:
each step is the product of two reflections, i.e. a rotation ``R_i``, and the frames are
the prefix products ``R_{i-1}···R_0`` applied to the first normal. The prefix products are
taken by a log-depth parallel scan over the samples (``ceil(log2 K)`` batched matrix
products instead of ``K`` sequential steps), vectorised over the whole batch.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch

from .._math import safe_norm
from .._queries import check_curve
from .._validation import as_float_tensor, broadcast_shapes, check_finite, check_positive_int
from ..arclength.pieces import piece_grid
from ..curves.base import Curve
from .rotations import matrix_to_quaternion, quaternion_continuity

Tensor = torch.Tensor

__all__ = [
    "Frame",
    "FrenetFrame",
    "curvature",
    "frenet_frame",
    "look_along",
    "rotation_minimizing_frame",
    "torsion",
    "unit_tangent",
    "up_frame",
]


# ---------------------------------------------------------------------------- helpers
def _check_3d(curve: Curve, what: str) -> None:
    if curve.dim != 3:
        raise ValueError(f"{what} needs a curve in 3D, got dim = {curve.dim}; embed a planar "
                         f"curve with a zero z coordinate (its normal is then the plane's)")


def _normalize(v: Tensor) -> Tensor:
    n = safe_norm(v)[..., None]
    return v / torch.where(n > 0, n, torch.ones_like(n))


def _dot(a: Tensor, b: Tensor) -> Tensor:
    return (a * b).sum(-1)


def _perpendicular(tangent: Tensor, up: Tensor | None) -> Tensor:
    """A unit vector orthogonal to ``tangent``: ``up`` projected, or the least-aligned axis."""
    eye = torch.eye(3, dtype=tangent.dtype, device=tangent.device)
    axis = eye[tangent.detach().abs().argmin(-1)]
    fallback = _normalize(axis - _dot(axis, tangent)[..., None] * tangent)
    if up is None:
        return fallback
    up = up.expand_as(tangent)
    r = up - _dot(up, tangent)[..., None] * tangent
    norm = safe_norm(r)
    ok = norm > 1e-6 * safe_norm(up).clamp(min=torch.finfo(r.dtype).tiny)
    return torch.where(ok[..., None], _normalize(r), fallback)


def _check_up(up, dtype: torch.dtype, device: torch.device) -> Tensor | None:
    if up is None:
        return None
    device_ = None if isinstance(up, Tensor) else device
    up = as_float_tensor("up", up, dtype=dtype, device=device_)
    if up.ndim < 1 or up.shape[-1] != 3:
        raise ValueError(f"up must have shape (3,) or (*batch, 3), got {tuple(up.shape)}")
    if up.device != device:
        raise ValueError(f"up is on {up.device} but the curve is on {device}")
    check_finite("up", up)
    if bool((safe_norm(up) == 0).any()):
        raise ValueError("up must be a non-zero vector")
    return up


def _rotate_about(v: Tensor, axis: Tensor, angle: Tensor) -> Tensor:
    """Rotate ``v`` (orthogonal to the unit ``axis``) about ``axis`` by ``angle`` (radians)."""
    c, s = torch.cos(angle)[..., None], torch.sin(angle)[..., None]
    return c * v + s * torch.linalg.cross(axis, v)


def _roll(roll, like: Tensor) -> Tensor | None:
    if roll is None:
        return None
    device = None if isinstance(roll, Tensor) else like.device
    roll = as_float_tensor("roll", roll, dtype=like.dtype, device=device)
    if roll.ndim > 0:
        try:
            broadcast_shapes(roll.shape, like.shape[:-1])
        except RuntimeError as err:
            raise ValueError(f"roll must be a number or broadcast to (*batch, N) = "
                             f"{tuple(like.shape[:-1])}, got shape {tuple(roll.shape)}") from err
    return roll


# ---------------------------------------------------------------------------- frames
class Frame(NamedTuple):
    """An orthonormal frame at each sample, ``binormal = tangent × normal``.

    Shape:
        - ``tangent``, ``normal``, ``binormal``: ``(*batch, N, 3)``.
    """

    tangent: Tensor
    normal: Tensor
    binormal: Tensor

    def matrix(self) -> Tensor:
        """Rotation matrices with columns ``(tangent, normal, binormal)``, ``(*batch, N, 3, 3)``."""
        return torch.stack([self.tangent, self.normal, self.binormal], dim=-1)

    def quaternion(self) -> Tensor:
        """Unit quaternions ``(x, y, z, w)`` of
        [`matrix`][torcharc.geometry.Frame.matrix], continuous along ``N``."""
        return quaternion_continuity(matrix_to_quaternion(self.matrix()))

    def camera_matrix(self) -> Tensor:
        """A camera looking along the tangent with ``normal`` as up (see
        [`look_along`][torcharc.geometry.look_along])."""
        return look_along(self.tangent, self.normal)

    def rolled(self, roll) -> Frame:
        """The frame turned about the tangent by ``roll`` radians (``(*batch, N)`` or scalar):
        ``normal' = cos φ·normal + sin φ·binormal``."""
        angle = _roll(roll, self.tangent)
        if angle is None:
            return self
        normal = _rotate_about(self.normal, self.tangent, angle)
        return Frame(self.tangent, normal, torch.linalg.cross(self.tangent, normal))


class FrenetFrame(NamedTuple):
    """The Frenet-Serret frame with curvature and torsion.

    ``defined`` is False where the curvature vanishes (straight pieces, inflections) and the
    normal is undefined; ``normal`` and ``binormal`` are 0 there.

    Shape:
        - ``tangent``, ``normal``, ``binormal``: ``(*batch, N, 3)``.
        - ``curvature``, ``torsion``, ``defined``: ``(*batch, N)``.
    """

    tangent: Tensor
    normal: Tensor
    binormal: Tensor
    curvature: Tensor
    torsion: Tensor
    defined: Tensor

    def frame(self) -> Frame:
        """The [`Frame`][torcharc.geometry.Frame] ``(tangent, normal, binormal)``."""
        return Frame(self.tangent, self.normal, self.binormal)


def unit_tangent(curve: Curve, t) -> Tensor:
    """Unit tangent ``P'(t) / ‖P'(t)‖`` (0 where the speed is 0).

    Args:
        curve: any [`Curve`][torcharc.Curve].
        t: curve parameters, ``(N,)``, ``(*batch, N)`` or a scalar.

    Returns:
        ``(*batch, N, D)`` unit tangents.

    Raises:
        TypeError: ``curve`` is not a Curve.
    """
    check_curve(curve)
    return _normalize(curve.derivatives(t, 1)[1])


def _cross_norm(v: Tensor, a: Tensor) -> Tensor:
    """``‖v × a‖`` in any dimension (2-D: the scalar cross product; else Lagrange's identity)."""
    if v.shape[-1] == 2:
        return (v[..., 0] * a[..., 1] - v[..., 1] * a[..., 0]).abs()
    if v.shape[-1] == 3:
        return safe_norm(torch.linalg.cross(v, a))
    gram = _dot(v, v) * _dot(a, a) - _dot(v, a) ** 2
    return torch.sqrt(gram.clamp(min=0.0))


def curvature(curve: Curve, t, *, signed: bool = False) -> Tensor:
    """Curvature ``κ = ‖P' × P''‖ / ‖P'‖³`` (any dimension; 0 where the speed is 0).

    Args:
        curve: any [`Curve`][torcharc.Curve].
        t: curve parameters, ``(N,)``, ``(*batch, N)`` or a scalar.
        signed: for planar curves, positive when turning left (counter-clockwise).

    Returns:
        ``(*batch, N)`` curvatures.

    Raises:
        TypeError: ``curve`` is not a Curve.
        ValueError: ``signed=True`` for a curve that is not 2-D.
    """
    check_curve(curve)
    if signed and curve.dim != 2:
        raise ValueError(f"signed curvature needs a planar (2-D) curve, got dim = {curve.dim}")
    _, v, a = curve.derivatives(t, 2)
    speed = safe_norm(v)
    den = speed**3
    num = (v[..., 0] * a[..., 1] - v[..., 1] * a[..., 0]) if signed else _cross_norm(v, a)
    return torch.where(den > 0, num / torch.where(den > 0, den, torch.ones_like(den)),
                       torch.zeros_like(num))


def _torsion(v: Tensor, a: Tensor, j: Tensor) -> Tensor:
    c = torch.linalg.cross(v, a)
    den = _dot(c, c)
    return torch.where(den > 0, _dot(c, j) / torch.where(den > 0, den, torch.ones_like(den)),
                       torch.zeros_like(den))


def torsion(curve: Curve, t) -> Tensor:
    """Torsion ``(P' × P'')·P''' / ‖P' × P''‖²`` of a 3-D curve (0 where ``κ = 0``).

    Args:
        curve: a 3-D [`Curve`][torcharc.Curve] (its family supplies the third derivative).
        t: curve parameters, ``(N,)``, ``(*batch, N)`` or a scalar.

    Returns:
        ``(*batch, N)`` torsions.

    Raises:
        TypeError: ``curve`` is not a Curve.
        ValueError: a curve that is not 3-D.
    """
    check_curve(curve)
    _check_3d(curve, "torsion")
    _, v, a, j = curve.derivatives(t, 3)
    return _torsion(v, a, j)


def frenet_frame(curve: Curve, t) -> FrenetFrame:
    """Frenet-Serret frame ``T, N, B``, curvature and torsion of a 3-D curve.

    ``T = P'/‖P'‖``, ``N`` = the unit component of ``P''`` orthogonal to ``T`` (towards the
    centre of curvature), ``B = T × N``. ``N`` flips where the curvature passes through 0;
    for camera paths prefer
    [`rotation_minimizing_frame`][torcharc.geometry.rotation_minimizing_frame].

    Args:
        curve: a 3-D [`Curve`][torcharc.Curve].
        t: curve parameters, ``(N,)``, ``(*batch, N)`` or a scalar.

    Returns:
        [`FrenetFrame`][torcharc.geometry.FrenetFrame] (``defined`` marks where ``κ > 0``).

    Raises:
        TypeError: ``curve`` is not a Curve.
        ValueError: a curve that is not 3-D.
    """
    check_curve(curve)
    _check_3d(curve, "frenet_frame")
    _, v, a, j = curve.derivatives(t, 3)
    tangent = _normalize(v)
    speed = safe_norm(v)
    c = torch.linalg.cross(v, a)
    cn = safe_norm(c)
    scale = speed * safe_norm(a)
    defined = (cn > 1e3 * torch.finfo(v.dtype).eps * scale) & (speed > 0)
    binormal = torch.where(defined[..., None], _normalize(c), torch.zeros_like(c))
    normal = torch.linalg.cross(binormal, tangent)
    den = speed**3
    kappa = torch.where(den > 0, cn / torch.where(den > 0, den, torch.ones_like(den)),
                        torch.zeros_like(cn))
    return FrenetFrame(tangent, normal, binormal, kappa, _torsion(v, a, j), defined)


def up_frame(curve: Curve, t, up=(0.0, 0.0, 1.0), *, roll=None) -> Frame:
    """A frame whose normal is ``up`` made orthogonal to the tangent (a level camera).

    Unlike the rotation-minimising frame the horizon stays level, at the price of a
    singularity where the tangent is parallel to ``up`` (the least-aligned axis is used).

    Args:
        curve: a 3-D [`Curve`][torcharc.Curve].
        t: curve parameters, ``(N,)``, ``(*batch, N)`` or a scalar.
        up: world up vector, ``(3,)`` or ``(*batch, 3)``.
        roll: optional extra turn about the tangent in radians, ``(*batch, N)`` or scalar.

    Returns:
        [`Frame`][torcharc.geometry.Frame] with fields of shape ``(*batch, N, 3)``.

    Raises:
        TypeError: ``curve`` is not a Curve.
        ValueError: a curve that is not 3-D, an ``up`` of the wrong shape or zero.
    """
    check_curve(curve)
    _check_3d(curve, "up_frame")
    tangent = unit_tangent(curve, t)
    up = _check_up(up, curve.dtype, curve.device)
    if up.ndim > 1 and tangent.ndim > 1:
        up = up[..., None, :]
    normal = _perpendicular(tangent, up)
    return Frame(tangent, normal, torch.linalg.cross(tangent, normal)).rolled(roll)


# ---------------------------------------------------------------------------- RMF
def _reflection_step(x0: Tensor, t0: Tensor, x1: Tensor, t1: Tensor
                     ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Reflection vectors and weights ``(v1, w1, v2, w2)`` of one double-reflection step.

    ``H_k = I - w_k v_k v_kᵀ`` with ``w_k = 2 / (v_k·v_k)`` (0 for a zero vector). A chord
    shorter than rounding is replaced by its limit direction ``t0 + t1``, so that steps of
    zero length are the identity rather than a reflection in a noisy plane.
    """
    eps = torch.finfo(x0.dtype).eps
    v1 = x1 - x0
    c1 = _dot(v1, v1)
    scale = (x0.detach().abs().amax(-1) + x1.detach().abs().amax(-1) + 1.0)
    tiny = c1.detach() <= (64 * eps * scale) ** 2
    v1 = torch.where(tiny[..., None], t0 + t1, v1)
    c1 = _dot(v1, v1)
    w1 = torch.where(c1 > 0, 2.0 / torch.where(c1 > 0, c1, torch.ones_like(c1)),
                     torch.zeros_like(c1))
    t_left = t0 - (w1 * _dot(v1, t0))[..., None] * v1
    v2 = t1 - t_left
    c2 = _dot(v2, v2)
    w2 = torch.where(c2 > 0, 2.0 / torch.where(c2 > 0, c2, torch.ones_like(c2)),
                     torch.zeros_like(c2))
    return v1, w1, v2, w2


def _apply_step(r: Tensor, step) -> Tensor:
    v1, w1, v2, w2 = step
    r = r - (w1 * _dot(v1, r))[..., None] * v1
    return r - (w2 * _dot(v2, r))[..., None] * v2


def _step_matrices(step) -> Tensor:
    v1, w1, v2, w2 = step
    eye = torch.eye(3, dtype=v1.dtype, device=v1.device)
    h1 = eye - w1[..., None, None] * v1[..., :, None] * v1[..., None, :]
    h2 = eye - w2[..., None, None] * v2[..., :, None] * v2[..., None, :]
    return h2 @ h1


def _prefix_products(m: Tensor) -> Tensor:
    """Inclusive scan ``C_i = M_i M_{i-1} ··· M_0`` over dim ``-3`` in ``ceil(log2 n)`` steps."""
    n = m.shape[-3]
    d = 1
    while d < n:
        m = torch.cat([m[..., :d, :, :], m[..., d:, :, :] @ m[..., :-d, :, :]], dim=-3)
        d *= 2
    return m


def rotation_minimizing_frame(curve: Curve, t, *, up=None, roll=None, closed: bool | None = None,
                              samples: int | None = None) -> Frame:
    """Rotation-minimising frame along a 3-D curve by double reflection (Wang et al. 2008).

    The frame is propagated along a reference grid of ``samples`` steps per curve piece
    (between [`breakpoints`][torcharc.Curve.breakpoints]) with a log-depth scan, and carried from
    the two grid nodes around each requested ``t`` by one more double-reflection step each
    (blended by the position between them, so the result is continuous in ``t``). Any
    ``t`` — unsorted, repeated, per curve — gets the frame of the one continuous RMF (the
    method's global error is ``O(h⁴)`` in the grid step ``h``).

    - ``up``: the first normal is ``up`` made orthogonal to the tangent at ``t = 0``
      (default: the coordinate axis least aligned with it).
    - ``closed`` (default ``curve.closed``): a closed loop's RMF generally comes back turned
      by an angle ``β`` about the tangent; the frame is then rolled by ``-β·s/L`` (``s`` the
      chord-measured distance along the grid) so that it closes exactly.
    - ``roll``: an extra turn about the tangent, in radians.

    Args:
        curve: a 3-D [`Curve`][torcharc.Curve].
        t: curve parameters, ``(N,)``, ``(*batch, N)`` or a scalar.
        up: ``(3,)`` or ``(*batch, 3)`` up vector for the first frame.
        roll: ``(*batch, N)`` or a scalar, radians, applied last.
        closed: apply the closing twist correction.
        samples: reference steps per curve piece (``>= 1``; default 32, and at least 256
            over the whole curve).

    Returns:
        [`Frame`][torcharc.geometry.Frame] with fields of shape ``(*batch, N, 3)``.

    Raises:
        TypeError: ``curve`` is not a Curve, non-int ``samples``.
        ValueError: a curve that is not 3-D, ``samples < 1``, a bad ``up`` or ``roll`` shape.
    """
    check_curve(curve)
    _check_3d(curve, "rotation_minimizing_frame")
    pieces = curve.breakpoints.shape[-1] - 1
    samples = (max(32, math.ceil(256 / pieces)) if samples is None
               else check_positive_int("samples", samples))
    closed = curve.closed if closed is None else bool(closed)
    up = _check_up(up, curve.dtype, curve.device)
    grid = piece_grid(curve.breakpoints.to(curve.dtype), samples)        # (K,) or (*batch, K)
    gx, gv = curve.derivatives(grid, 1)                                  # (*batch, K, 3)
    gt = _normalize(gv)
    first = _perpendicular(gt[..., 0, :], up)                            # (*batch, 3)
    prefix = _prefix_products(_step_matrices(_reflection_step(
        gx[..., :-1, :], gt[..., :-1, :], gx[..., 1:, :], gt[..., 1:, :])))
    normals = torch.cat([first[..., None, :], (prefix @ first[..., None, :, None])[..., 0]],
                        dim=-2)
    normals = _normalize(normals - _dot(normals, gt)[..., None] * gt)   # re-orthogonalise

    twist = None
    if closed:
        end, start, axis = normals[..., -1, :], normals[..., 0, :], gt[..., 0, :]
        beta = torch.atan2(_dot(axis, torch.linalg.cross(end, start)), _dot(end, start))
        chord = safe_norm(torch.diff(gx, dim=-2))
        run = torch.cat([torch.zeros_like(chord[..., :1]), chord.cumsum(-1)], dim=-1)
        total = run[..., -1:]
        fraction = run / torch.where(total > 0, total, torch.ones_like(total))
        twist = beta[..., None] * fraction                               # (*batch, K)

    # Carry the grid frame at the node below each query to the query.
    tq = as_float_tensor("t", t, dtype=curve.dtype,
                         device=None if isinstance(t, Tensor) else curve.device)
    scalar = tq.ndim == 0
    if scalar:
        tq = tq.reshape(1)
    qx, qv = curve.derivatives(tq, 1)
    tq = tq.clamp(0.0, 1.0)
    qt = _normalize(qv)
    batch = qx.shape[:-2]
    grid = grid.expand(*batch, grid.shape[-1])
    tq_rows = tq.detach().expand(*batch, qx.shape[-2]).contiguous()
    k = torch.searchsorted(grid.contiguous(), tq_rows, right=True) - 1
    k = k.clamp(0, grid.shape[-1] - 2)

    def pick(values: Tensor, index: Tensor) -> Tensor:     # (*b, K, 3) -> (*batch, N, 3)
        values = values.expand(*batch, *values.shape[-2:])
        return values.gather(-2, index[..., None].expand(*index.shape, values.shape[-1]))

    # Carry the frames of both enclosing nodes to the query (one step forward from below,
    # one backward from above) and blend their tiny difference by the position in the
    # interval, so the frame is continuous at the nodes, not only accurate.
    g0, g1 = grid.gather(-1, k), grid.gather(-1, k + 1)
    # A zero-width grid interval (a batch's padding pieces at t = 1) holds only its node.
    width = g1 - g0
    frac = torch.where(width > 0, (tq.expand_as(g0) - g0) / torch.where(width > 0, width, 1.0),
                       0.0).clamp(0.0, 1.0)
    below = [pick(v, k) for v in (gx, gt, normals)]
    above = [pick(v, k + 1) for v in (gx, gt, normals)]
    forward = _apply_step(below[2], _reflection_step(below[0], below[1], qx, qt))
    backward = _apply_step(above[2], _reflection_step(above[0], above[1], qx, qt))
    forward = _normalize(forward - _dot(forward, qt)[..., None] * qt)
    backward = _normalize(backward - _dot(backward, qt)[..., None] * qt)
    gap = torch.atan2(_dot(qt, torch.linalg.cross(forward, backward)), _dot(forward, backward))
    angle = frac * gap
    if twist is not None:
        tw = twist.expand(*batch, twist.shape[-1])
        angle = angle + torch.lerp(tw.gather(-1, k), tw.gather(-1, k + 1), frac)
    normal = _rotate_about(forward, qt, angle)
    frame = Frame(qt, normal, torch.linalg.cross(qt, normal)).rolled(roll)
    if scalar:
        frame = Frame(*(f[..., 0, :] for f in frame))
    return frame


def look_along(forward: Tensor, up) -> Tensor:
    """Camera rotation looking along ``forward`` with ``up`` as the top of the image.

    The OpenGL / glTF / three.js camera convention: the camera looks down its local ``-Z``
    with ``+Y`` up and ``+X`` right, so the columns are ``(right, up', -forward)`` with
    ``right = forward × up`` normalised and ``up' = right × forward``.

    Args:
        forward: ``(..., 3)`` viewing directions (need not be unit).
        up: ``(..., 3)`` or ``(3,)`` up hints (need not be orthogonal to ``forward``).

    Returns:
        ``(..., 3, 3)`` rotation matrices (camera to world).

    Raises:
        ValueError: a last dimension that is not 3.
    """
    up = as_float_tensor("up", up, dtype=forward.dtype,
                         device=None if isinstance(up, Tensor) else forward.device)
    if forward.shape[-1] != 3 or up.shape[-1] != 3:
        raise ValueError(f"forward and up must end in 3 coordinates, got shapes "
                         f"{tuple(forward.shape)} and {tuple(up.shape)}")
    f = _normalize(forward)
    u = _perpendicular(f, up)
    right = torch.linalg.cross(f, u)
    return torch.stack([right, u, -f], dim=-1)

