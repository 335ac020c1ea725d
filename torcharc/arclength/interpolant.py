"""The table's high-order interpolant: ``s(t)`` per interval from Gauss–Legendre speed samples.

On a table interval ``[t_k, t_{k+1}]`` (``y = (t - t_k)/Δt``) the speed is sampled at the
``n`` Gauss–Legendre nodes; ``p``, the polynomial of degree ``n - 1`` through the samples, is
written as a Chebyshev series in ``z = 2y - 1`` and integrated term by term:

    s(y) = s_k + Δt·Q(y),   Q(y) = ∫_0^y p,   Q(1) = Σ_j w_j v_j = h/Δt,

so ``s_{k+1} - s_k = h`` is the ``n``-point Gauss–Legendre length (exact for degree
``2n - 1``) and ``s(y)`` inside the interval is as accurate as ``p`` is, which converges
geometrically in ``n`` where the speed is smooth (between slow points and joints). The
last two Chebyshev coefficients of ``p`` estimate that error. ``t(s)`` is ``s(y) = s*``
solved by safeguarded Newton on ``F = Q/Q(1)`` from a monotone cubic start; every step is
one evaluation of the two series (no evaluation of the curve).

Shapes: speed samples ``v`` ``(*batch, I, n)``; lookup columns ``(2n + 3, *batch, I)``.
"""

from __future__ import annotations

import functools

import numpy as np
import torch

from .gauss import gauss_legendre

Tensor = torch.Tensor

#: Gauss–Legendre nodes per interval, per dtype: float64 aims at 1e-10 of ``L``, float32 at
#: a few 1e-7 (fewer nodes, more intervals; float32's rounding floor comes sooner).
NODES = {torch.float64: 12, torch.float32: 8}
#: The error falls about as ``h^order`` when an interval is split (the series' convergence,
#: taken conservatively below its ``h^n`` asymptote so that one layout mostly suffices).
def order(n: int) -> int:
    """The order ``q`` used to predict how many parts an interval needs, ``err ~ h^q``."""
    return max(2, (3 * n) // 4)


def nodes_for(dtype: torch.dtype) -> int:
    """Gauss–Legendre nodes per interval of a ``"gauss"`` table of this dtype."""
    return NODES.get(dtype, NODES[torch.float32])


@functools.lru_cache(maxsize=16)
def _maps_f64(n: int) -> tuple[np.ndarray, ...]:
    """Float64 maps from ``n`` speed samples at the Gauss–Legendre nodes of ``[0, 1]``:
    ``A`` ``(n, n)`` to the Chebyshev coefficients of ``p`` (``a = v @ A``), ``M``
    ``(n, n + 1)`` to those of ``Q = ∫_0^y p`` (``b = v @ M``)."""
    x = np.array(gauss_legendre_np(n)[0])
    z = 2 * x - 1
    V = np.polynomial.chebyshev.chebvander(z, n - 1)            # (n, n): T_k(z_j)
    Ainv = np.linalg.inv(V)                                      # a = Ainv @ v
    # ∫_{-1}^{z} Σ a_k T_k dz, times dy/dz = 1/2.
    I = np.zeros((n + 1, n))
    for k in range(n):
        e = np.zeros(n)
        e[k] = 1.0
        I[:, k] = np.polynomial.chebyshev.chebint(e, lbnd=-1)[: n + 1] / 2
    A = Ainv.T                                                   # v @ A = a
    M = (I @ Ainv).T                                             # v @ M = b
    return A, M


def gauss_legendre_np(n: int):
    x, w = np.polynomial.legendre.leggauss(n)
    return (x + 1) / 2, w / 2


def maps(n: int, dtype: torch.dtype, device: torch.device) -> tuple[Tensor, Tensor]:
    """``(A, M)`` of `_maps_f64` as tensors of ``dtype`` on ``device`` (cached per grad
    mode: one made without gradients may be an inference tensor, which autograd cannot
    save)."""
    return _maps(n, dtype, device, torch.is_grad_enabled())


@functools.lru_cache(maxsize=16)
def _maps(n: int, dtype: torch.dtype, device: torch.device, grad: bool) -> tuple[Tensor, Tensor]:
    A, M = _maps_f64(n)
    return (torch.tensor(A, dtype=dtype, device=device),
            torch.tensor(M, dtype=dtype, device=device))


def lengths_and_errors(v: Tensor, dt: Tensor) -> tuple[Tensor, Tensor]:
    """Each interval's length ``h = Δt·Σ w_j v_j`` and the estimated error of its ``s(y)``,
    ``Δt·(|a_{n-2}| + |a_{n-1}|)`` (the last Chebyshev coefficients of the speed's
    interpolant; the series converges geometrically, so the omitted ones are smaller).
    Shapes: ``v`` ``(*batch, I, n)``, ``dt`` ``(*batch, I)``; returns two ``(*batch, I)``."""
    n = v.shape[-1]
    _, w = gauss_legendre(n, v.dtype, v.device)
    A, _ = maps(n, v.dtype, v.device)
    h = torch.matmul(v, w) * dt
    tail = torch.matmul(v, A[:, -2:]).abs().sum(-1)
    return h, tail * dt


def columns(v: Tensor) -> Tensor:
    """Lookup columns ``(2n + 3, *batch, I)`` (each contiguous) from detached speed
    samples: ``F``'s Chebyshev coefficients (``n + 1``, ``F = Q/Q(1)``: 0 at ``y = 0``, 1
    at ``y = 1``), those of ``F' = p/Q(1)`` (``n``), and the slope ratios ``r0, r1`` of the
    monotone cubic start (``1/F'`` at the ends, Fritsch–Carlson-limited to ``[0, 3]``).
    An interval of zero length gets ``F = y``."""
    n = v.shape[-1]
    A, M = maps(n, v.dtype, v.device)
    b = torch.matmul(v, M)
    a = torch.matmul(v, A)
    q1 = b.sum(-1, keepdim=True)                                 # Q(1) = Σ_k b_k T_k(1)
    live = q1 > 0
    inv = torch.where(live, 1 / torch.where(live, q1, torch.ones_like(q1)), torch.zeros_like(q1))
    b, a = b * inv, a * inv
    # F = y where the interval has no length: (1 + z)/2.
    line = torch.zeros_like(b)
    line[..., :2] = 0.5
    b = torch.where(live, b, line)
    sign = torch.ones(n, dtype=v.dtype, device=v.device)
    sign[1::2] = -1
    d0 = torch.where(live, (a * sign).sum(-1, keepdim=True), torch.ones_like(q1))
    d1 = torch.where(live, a.sum(-1, keepdim=True), torch.ones_like(q1))
    r = [torch.where(d > 1 / 3, 1 / torch.where(d > 1 / 3, d, torch.ones_like(d)),
                     torch.full_like(d, 3.0)) for d in (d0, d1)]
    return torch.cat([b, a, *r], -1).movedim(-1, 0).contiguous()


def series(v: Tensor) -> Tensor:
    """``Q``'s Chebyshev coefficients ``(n + 1, *batch, I)`` from speed samples ``v``
    ``(*batch, I, n)``, differentiable in them: the table's ``s(y) = s_k + Δt·Q(y)``."""
    _, M = maps(v.shape[-1], v.dtype, v.device)
    return torch.matmul(v, M).movedim(-1, 0)


def gathered(cols: Tensor, k: Tensor) -> list[Tensor]:
    """Each column of ``cols`` ``(C, *batch, I)`` at intervals ``k`` ``(*batch, N)``."""
    return [torch.gather(c, -1, k) for c in cols.unbind(0)]


def clenshaw(cs: list[Tensor], z: Tensor) -> Tensor:
    """``Σ_k c_k T_k(z)`` by Clenshaw's recurrence (stable for ``|z| <= 1``)."""
    b1 = torch.zeros_like(z)
    b2 = torch.zeros_like(z)
    two_z = 2 * z
    for c in reversed(cs[1:]):
        b1, b2 = torch.addcmul(c - b2, two_z, b1), b1
    return torch.addcmul(cs[0] - b2, z, b1)


def slope(cs: list[Tensor], y: Tensor, n: int) -> Tensor:
    """``dF/dy`` at ``y`` from the gathered columns ``cs``."""
    return clenshaw(cs[n + 1: 2 * n + 1], 2 * y - 1)


# Newton steps for every query, then for the few still moving.
_FIRST_STEPS = 3
_MORE_STEPS = 64


def _newton_step(cs, x, y, lo, hi, n):
    """One safeguarded Newton step on ``F(y) = x``: the new ``y``, bracket and step size."""
    z = 2 * y - 1
    f = clenshaw(cs[: n + 1], z) - x
    dF = clenshaw(cs[n + 1: 2 * n + 1], z)
    lo = torch.where(f <= 0, y, lo)
    hi = torch.where(f >= 0, y, hi)
    ok = dF > 0
    newton = y - f / torch.where(ok, dF, torch.ones_like(dF))
    # A step past the bracket goes halfway from y to the bracket's end instead; one where
    # F' <= 0 bisects the bracket.
    new = torch.where(newton > hi, 0.5 * (y + hi), torch.where(newton < lo, 0.5 * (y + lo),
                                                               newton))
    new = torch.where(ok, new, 0.5 * (lo + hi))
    return new, lo, hi, (new - y).abs()


def invert(cs: list[Tensor], x: Tensor, n: int, *, iterations: int | None = None) -> Tensor:
    """``y`` in ``[0, 1]`` with ``F(y) = x`` per query, from the gathered columns ``cs``
    (see `columns`) and fractions ``x`` ``(*batch, N)`` of the interval's length.

    Starts from the monotone cubic through the ends with the end slopes ``1/F'``, then
    Newton steps on ``F``, each kept inside the bracket that the signs of ``F - x`` leave
    (a step that leaves it, or meets ``F' <= 0``, is a bisection). Newton converges
    quadratically, so a query whose step is below ``sqrt(eps)/10`` is at rounding level
    after it; after 3 steps for all, those still moving go on alone (up to 64 more).
    ``iterations`` fixes the count instead (as under ``torch.compile``, where nothing is
    read back; there 4).
    """
    r0, r1 = cs[-2], cs[-1]
    y = x * (r0 + x * ((3 - 2 * r0 - r1) + x * (r0 + r1 - 2)))
    y = y.clamp(0.0, 1.0)
    lo, hi = torch.zeros_like(y), torch.ones_like(y)
    if iterations is not None or torch.compiler.is_compiling():
        for _ in range(4 if iterations is None else iterations):
            y, lo, hi, _ = _newton_step(cs, x, y, lo, hi, n)
        return y
    small = 0.1 * torch.finfo(y.dtype).eps ** 0.5
    for _ in range(_FIRST_STEPS):
        y, lo, hi, step = _newton_step(cs, x, y, lo, hi, n)
        if bool((step <= small).all()):
            return y
    # The few queries still moving (next to a zero speed, where Newton from above only
    # halves its distance at first) go on alone.
    active = torch.nonzero((step > small).flatten()).squeeze(-1)
    flat = [c.flatten().index_select(0, active) for c in cs]
    ya, la, ha, xa = (v.flatten().index_select(0, active) for v in (y, lo, hi, x))
    for _ in range(_MORE_STEPS):
        ya, la, ha, step = _newton_step(flat, xa, ya, la, ha, n)
        if bool((step <= small).all()):
            break
    return y.flatten().index_copy(0, active, ya).view_as(y)
