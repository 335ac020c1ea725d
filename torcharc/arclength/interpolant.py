"""The table's high-order interpolant: ``s(t)`` per interval from Gauss–Legendre speed samples.

On a table interval ``[t_k, t_{k+1}]`` (``y = (t - t_k)/Δt``) the speed is sampled at the
``n`` Gauss–Legendre nodes; ``p``, the polynomial of degree ``n - 1`` through the samples, is
written as a Chebyshev series in ``z = 2y - 1`` and integrated term by term:

    s(y) = s_k + Δt·Q(y),   Q(y) = ∫_0^y p,   Q(1) = Σ_j w_j v_j = h/Δt,

so ``s_{k+1} - s_k = h`` is the ``n``-point Gauss–Legendre length (exact for degree
``2n - 1``) and ``s(y)`` inside the interval is as accurate as ``p`` is, which converges
geometrically in ``n`` where the speed is smooth (between slow points and joints). The
last two Chebyshev coefficients of ``p`` estimate that error. ``t(s)`` is ``s(y) = s*``
solved by safeguarded Newton on ``F = Q/Q(1)`` from a quintic Hermite start; every step is
one evaluation of the two series (no evaluation of the curve).

Shapes: speed samples ``v`` ``(*batch, I, n)``; lookup columns ``(2n + 7, *batch, I)``.
"""

from __future__ import annotations

import numpy as np
import torch

from .._math import cached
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


#: The node counts a ``"gauss"`` table may be asked for (those its first layout is calibrated
#: for, see `zero_layout`).
NODE_CHOICES = (8, 12, 16)
#: A table built for at most this many queries per curve takes more nodes (12 in float32,
#: 16 in float64): fewer, longer intervals make its build, the larger part of such a call,
#: cheaper, and the few lookups pay little for the longer series. Measured on training
#: steps of 1024 cubic splines (benchmarks/train_step.py's model, 1 to 8 segments,
#: alternating steps in one process): in float32 12 nodes cost 0.73-1.00 of 8 at N <= 64,
#: 0.91-1.13 at N = 96-128 and 1.38 at N = 1001 (16 nodes: 1.02 of 12 at N = 64); in
#: float64 16 nodes cost 0.87 of 12 at N = 64 and 1.24 at N = 1001. (A rule by the number
#: of targets alone gives each curve of a ragged batch the count it gets alone.)
FEW_QUERIES = 64
_FEW_QUERIES_NODES = {torch.float64: 16, torch.float32: 12}


def nodes_for(dtype: torch.dtype, queries: int | None = None) -> int:
    """Gauss–Legendre nodes per interval of a ``"gauss"`` table of this dtype; ``queries``:
    how many targets per curve the call that builds it answers, if known (at most
    `FEW_QUERIES` take 16 nodes in float64, 12 in float32)."""
    table = _FEW_QUERIES_NODES if queries is not None and queries <= FEW_QUERIES else NODES
    return table.get(dtype, table[torch.float32])


@cached(maxsize=16)
def _maps_f64(n: int) -> tuple[np.ndarray, ...]:
    """Float64 maps from ``n`` speed samples at the Gauss–Legendre nodes of ``[0, 1]``:
    ``A`` ``(n, n)`` to the Chebyshev coefficients of ``p`` (``a = v @ A``), ``M``
    ``(n, n + 1)`` to those of ``Q = ∫_0^y p`` (``b = v @ M``), ``P`` ``(n, n)`` to the
    power-form coefficients of ``p`` in ``z`` (``v @ P``: ``p = Σ_j m_j z^j``)."""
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
    # Row k of C: T_k in powers of z.
    C = np.zeros((n, n))
    for k in range(n):
        e = np.zeros(n)
        e[k] = 1.0
        C[k, : k + 1] = np.polynomial.chebyshev.cheb2poly(e)
    return A, M, A @ C                                           # v @ (A C) = a @ C


def gauss_legendre_np(n: int):
    x, w = np.polynomial.legendre.leggauss(n)
    return (x + 1) / 2, w / 2


def maps(n: int, dtype: torch.dtype, device: torch.device) -> tuple[Tensor, ...]:
    """``(A, M, P)`` of `_maps_f64` as tensors of ``dtype`` on ``device`` (cached per grad
    mode: one made without gradients may be an inference tensor, which autograd cannot
    save)."""
    return _maps(n, dtype, device, torch.is_grad_enabled())


@cached(maxsize=16)
def _maps(n: int, dtype: torch.dtype, device: torch.device, grad: bool) -> tuple[Tensor, ...]:
    return tuple(torch.tensor(m, dtype=dtype, device=device) for m in _constants(n)[0])


def _constants(n: int) -> tuple[tuple[list, ...], list]:
    """``_maps_f64(n)`` and the rows of `_column_map` as nested lists of Python floats,
    made once per ``n`` (those of `NODES` at import: inside ``torch.compile`` they are then
    constants, with no call into NumPy to trace)."""
    made = _CONSTANTS.get(n)
    if made is None:
        made = _CONSTANTS[n] = (tuple(m.tolist() for m in _maps_f64(n)),
                                _column_rows(n).tolist())
    return made


def lengths_and_errors(v: Tensor, dt: Tensor) -> tuple[Tensor, Tensor]:
    """Each interval's length ``h = Δt·Σ w_j v_j`` and the estimated error of its ``s(y)``,
    ``Δt·(|a_{n-2}| + |a_{n-1}|)`` (the last Chebyshev coefficients of the speed's
    interpolant; the series converges geometrically, so the omitted ones are smaller).
    Shapes: ``v`` ``(*batch, I, n)``, ``dt`` ``(*batch, I)``; returns two ``(*batch, I)``."""
    n = v.shape[-1]
    _, w = gauss_legendre(n, v.dtype, v.device)
    A = maps(n, v.dtype, v.device)[0]
    h = torch.matmul(v, w) * dt
    tail = torch.matmul(v, A[:, -2:]).abs().sum(-1)
    return h, tail * dt


def columns(v: Tensor) -> Tensor:
    """Lookup columns ``(2n + 7, *batch, I)`` (each contiguous) from detached speed
    samples: ``F``'s Chebyshev coefficients (``n + 1``, ``F = Q/Q(1)``: 0 at ``y = 0``, 1
    at ``y = 1``), ``F' = p/Q(1)`` in powers of ``2z`` (``n``: Newton's slope, one Horner
    step per term; its rounding slows Newton by a factor near ``1 + eps``, the root is
    ``F``'s), and the power-form coefficients
    ``c_1 … c_5`` of the start, the quintic Hermite interpolant of the inverse ``y(x)``
    through both ends with its slopes ``1/F'`` and curvatures ``-F''/F'^3`` there. Where an
    end is slow (``F' < 1/3``, its slope Fritsch–Carlson-limited to 3) or a curvature is
    large, the start is the monotone cubic through the ends and slopes instead. The last
    column says which end the start limited (`_limited_ends`: 1 the start, 2 the end, else
    0; a property of the interval, made once here rather than from five columns per
    query). An interval of zero length gets ``F = y``.

    Every quantity is linear in the samples before the division by ``Q(1)``: one product
    with a ``(2n + 7, n)`` map (`_column_map`), laid out column by column as the lookups
    gather them, whose rows for ``F'``, ``F''`` at both ends and ``Q(1)`` the start's
    coefficients then replace, and whose last (zero) row the limited end: no transposing
    copy, no concatenation."""
    n = v.shape[-1]
    lead = v.shape[:-1]
    flat = v.reshape(-1, n)
    cols = torch.matmul(_column_map(n, v.dtype, v.device, torch.is_grad_enabled()), flat.T)
    q1 = cols[2 * n + 5: 2 * n + 6].clone()                      # Q(1) = Σ_j w_j v_j
    live = q1 > 0
    inv = torch.where(live, 1 / torch.where(live, q1, torch.ones_like(q1)), torch.zeros_like(q1))
    scaled = cols[: 2 * n + 5].mul_(inv)
    # F = y where the interval has no length: (1 + z)/2, F' = 1.
    b, m = scaled[: n + 1], scaled[n + 1: 2 * n + 1]
    line = torch.zeros_like(b[:, :1])
    line[:2] = 0.5
    torch.where(live, b, line, out=b)
    flat_slope = torch.zeros_like(m[:, :1])
    flat_slope[0] = 1.0
    torch.where(live, m, flat_slope, out=m)
    start = _start(scaled[2 * n + 1:], live)
    cols[2 * n + 1: 2 * n + 6] = start
    cols[2 * n + 6] = _limited_ends(start)
    return cols.view(cols.shape[0], *lead)


@cached(maxsize=16)
def _column_map(n: int, dtype: torch.dtype, device: torch.device, grad: bool) -> Tensor:
    """``(2n + 7, n)``: from ``n`` speed samples to ``Q``'s Chebyshev coefficients
    (``n + 1``), ``p``'s power-form coefficients in ``w = 2z`` (``n``: ``m_j/2^j``), the
    four end values ``p(0), p(1), dp/dy(0), dp/dy(1)`` of `_start`, ``Q(1)``, and a zero
    row (the limited end's column)."""
    return torch.tensor(_constants(n)[1], dtype=dtype, device=device)


def _column_rows(n: int) -> np.ndarray:
    """The float64 rows of `_column_map`."""
    A, M, P = _maps_f64(n)
    k = np.arange(n)
    sign = 1.0 - 2.0 * (k % 2)                       # T_k(-1) = (-1)^k
    # F'' = 2 dF'/dz, with T_k'(1) = k² and T_k'(-1) = (-1)^(k+1) k².
    ends = A @ np.stack([sign, np.ones(n), -2 * sign * k * k, 2.0 * k * k], -1)
    return np.concatenate([M.T, (P * 0.5 ** k).T, ends.T, M.sum(-1)[None], np.zeros((1, n))],
                          0)


_CONSTANTS: dict[int, tuple[tuple[list, ...], list]] = {}
for _n in NODE_CHOICES:
    _constants(_n)


#: Largest curvature ``|y''|`` of the inverse at an end that the quintic start takes (beyond
#: it the slope changes too fast for a polynomial start; the cubic's is used).
_MAX_CURVATURE = 32.0


def _start(ends: Tensor, live: Tensor) -> Tensor:
    """Power-form coefficients ``(5, *rest)`` of the start ``y(x) = Σ_{j=1}^5 c_j x^j``
    from ``F'`` and ``F''`` at both ends, ``ends`` ``(4, *rest)`` (see `_column_map`)."""
    # Both ends at once, as (2, *rest) rows: the same values as end by end, in half the
    # tensor operations (a table is made of a few of them per interval).
    d = torch.where(live, ends[:2], 1.0)
    e = torch.where(live, ends[2:], 0.0)
    steep = d > 1 / 3
    # The inverse's slopes 1/F' (3 where F' <= 1/3: a slow end, Fritsch–Carlson-limited).
    r = torch.where(steep, 1 / d, 3.0)
    # The inverse's curvature y'' = -F''/F'^3 = -F''·r^3 at each end.
    c = -e * r ** 3
    quintic = (steep & (c.abs() <= _MAX_CURVATURE)).all(0, keepdim=True)
    r0, r1 = r[:1], r[1:]
    # The cubic's own curvatures: with them the quintic is the cubic.
    cubic = torch.cat([2 * (3 - 2 * r0 - r1), 2 * r0 + 4 * r1 - 6])
    c = torch.where(quintic, c, cubic)
    c0, c1 = c[:1], c[1:]
    # y = r0 x + c0/2 x² + p3 x³ + p4 x⁴ + p5 x⁵ with y(1) = 1, y'(1) = r1, y''(1) = c1.
    A, B, C = 1 - r0 - c0 / 2, r1 - r0 - c0, c1 - c0
    return torch.cat([r0, c0 / 2, 10 * A - 4 * B + C / 2, -15 * A + 7 * B - C,
                      6 * A - 3 * B + C / 2], 0)


def series(v: Tensor) -> Tensor:
    """``Q``'s Chebyshev coefficients ``(n + 1, *batch, I)`` from speed samples ``v``
    ``(*batch, I, n)``, differentiable in them: the table's ``s(y) = s_k + Δt·Q(y)``."""
    M = maps(v.shape[-1], v.dtype, v.device)[1]
    return torch.matmul(v, M).movedim(-1, 0)


# Up to this many gathered values a lookup gathers all its columns in one operation (its
# backward one scatter): fewer, larger operations. Beyond, one column at a time: each
# column then stays in cache while its queries read it, and no result is so large that
# the allocator maps fresh pages for it (2–3× faster at a million queries).
ONE_GATHER = 1 << 20


def gathered(cols: Tensor, k: Tensor) -> list[Tensor]:
    """Each column of ``cols`` ``(C, *batch, I)`` at intervals ``k`` ``(*batch, N)``, each
    contiguous."""
    if k.numel() * cols.shape[0] > ONE_GATHER:
        return [torch.gather(c, -1, k) for c in cols.unbind(0)]
    index = k.unsqueeze(0).expand(cols.shape[0], *k.shape)
    return list(torch.gather(cols.expand(cols.shape[0], *k.shape[:-1], cols.shape[-1]), -1,
                             index).unbind(0))


def clenshaw(cs: list[Tensor], z: Tensor) -> Tensor:
    """``Σ_k c_k T_k(z)`` by Clenshaw's recurrence (stable for ``|z| <= 1``)."""
    b1 = torch.zeros_like(z)
    b2 = torch.zeros_like(z)
    two_z = 2 * z
    for c in reversed(cs[1:]):
        b1, b2 = torch.addcmul(c - b2, two_z, b1), b1
    return torch.addcmul(cs[0] - b2, z, b1)


def _clenshaw_(cs: list[Tensor], w: Tensor) -> Tensor:
    """``Σ_k c_k T_k(w/2)`` (`clenshaw` at ``z = w/2``) without autograd, in two buffers
    (no temporaries per term); ``w = 2z`` is the recurrence's factor."""
    if len(cs) < 3:
        return clenshaw(cs, w / 2)
    b2 = cs[-1].clone()
    b1 = torch.addcmul(cs[-2], w, b2)
    for c in reversed(cs[1:-2]):
        # b_k = c_k + 2z·b_{k+1} - b_{k+2}, written over b_{k+2}.
        torch.sub(c, b2, out=b2).addcmul_(w, b1)
        b1, b2 = b2, b1
    return torch.sub(cs[0], b2, out=b2).addcmul_(w, b1, value=0.5)


def _horner_(cs: list[Tensor], w: Tensor) -> Tensor:
    """``Σ_j c_j w^j`` without autograd, in one buffer."""
    acc = cs[-1].clone()
    for c in reversed(cs[:-1]):
        torch.addcmul(c, acc, w, out=acc)
    return acc


def slope(cs: list[Tensor], y: Tensor, n: int) -> Tensor:
    """``dF/dy`` at ``y`` from the gathered columns ``cs`` (no gradient)."""
    with torch.no_grad():
        return _horner_(cs[n + 1: 2 * n + 1], 4 * y - 2)


# Newton steps for the few still moving after the steps for all (see `invert`).
_MORE_STEPS = 64
# Newton steps of every query under torch.compile, where none can go on alone: next to a
# slow end (F' -> 0) Newton from the start takes a few linear steps before it converges.
_COMPILED_STEPS = 16


def first_steps(dtype: torch.dtype) -> int:
    """Newton steps taken by every query of this dtype before the few still moving go on
    alone: from the quintic start (median error ~1e-7, 99 % within 5e-5 on random cubics)
    one step reaches float32's rounding for ~98 % of the queries, two float64's for
    ~99.8 %."""
    return 2 if torch.finfo(dtype).eps < 1e-10 else 1


def _newton_step(cs, x, y, lo, hi, n, slow_end: Tensor | None = None):
    """One safeguarded Newton step on ``F(y) = x``: the new ``y``, bracket and step size.

    ``y`` is one end of the bracket once it is updated (``F - x`` has a sign there), so a
    Newton step that leaves the bracket, or one where ``F' <= 0`` (taken as the smallest
    positive slope, so its step leaves it), is the bracket's bisection.

    ``slow_end`` (per query: 1 where the interval's start is slow, 2 its end, else 0): next
    to a zero of the speed ``F ≈ c·y²``, where Newton on ``F`` only halves its distance a
    step, the step is Newton's on ``√F = √x`` (``√(1 - F) = √(1 - x)`` at the end), whose
    slope does not vanish there: quadratic convergence again."""
    w = torch.mul(y, 4).sub_(2)                                  # 2z, z = 2y - 1
    F = _clenshaw_(cs[: n + 1], w)
    f = F - x
    dF = _horner_(cs[n + 1: 2 * n + 1], w).clamp_min_(torch.finfo(y.dtype).tiny)
    lo = torch.where(f <= 0, y, lo)
    hi = torch.where(f >= 0, y, hi)
    step = f / dF
    if slow_end is not None:
        start = slow_end == 1
        a = torch.where(start, F, 1 - F)
        root = a.clamp_min(0).sqrt()
        # g = √a - √b, dg/dy = ±F'/(2√a): the step g/g' is ±2√a(√a - √b)/F'.
        rooted = 2 * root * (root - torch.where(start, x, 1 - x).clamp_min(0).sqrt()) / dF
        step = torch.where((slow_end > 0) & (a > 0),
                           torch.where(start, rooted, -rooted), step)
    new = y - step
    new = torch.where(new.clamp(lo, hi) == new, new, (lo + hi).mul_(0.5))
    return new, lo, hi, (new - y).abs_()


#: An interval end whose slope ``F'`` is under this (the interval's mean slope is 1) is
#: slow: the Newton steps of the queries still moving go by its square root (`_newton_step`).
_SLOW_SLOPE = 0.1


def _limited_ends(c: Tensor) -> Tensor:
    """Per interval, the end whose slope the start limited (``F' <= 1/3``, the inverse's
    slope held at 3; 1 the start, 2 the end, else 0, in the columns' dtype), from the
    start's coefficients ``c_1 … c_5`` ``(5, *rest)``: ``y'(0) = c_1``,
    ``y'(1) = Σ j·c_j``."""
    r0 = c[0]
    r1 = c[0] + 2 * c[1] + 3 * c[2] + 4 * c[3] + 5 * c[4]
    return torch.where(r0 >= 3, 1.0, torch.where(r1 >= 3 - 1e-6, 2.0, 0.0))


def _slow_ends(cs: list[Tensor], n: int) -> Tensor:
    """Per query, the slower end of its interval where it is slow (1 its start, 2 its end,
    else 0), from the gathered slope columns: ``F'`` at ``y = 0`` and ``y = 1``."""
    slope = cs[n + 1: 2 * n + 1]
    d0 = _horner_(slope, torch.full_like(slope[0], -2.0))
    d1 = _horner_(slope, torch.full_like(slope[0], 2.0))
    return torch.where(torch.minimum(d0, d1) < _SLOW_SLOPE, torch.where(d0 <= d1, 1, 2), 0)


def converged_step(dtype: torch.dtype, tol: float | None) -> float:
    """The Newton step on ``F`` below which a query stops: ``sqrt(eps)/10`` (the next step
    would be at rounding level), or for a table with tolerance ``tol`` the larger
    ``sqrt(tol/1000)``. The error after a step of ``δ`` is about ``K·δ²`` (``K = F''/2F'``,
    a few at most in a table's intervals) in units of the interval, so a query stopped there
    is within ``tol/100`` of ``L``, a hundredth of what the interpolant may err."""
    small = 0.1 * torch.finfo(dtype).eps ** 0.5
    return small if tol is None else max(small, (tol / 1000) ** 0.5)


def invert(cs: list[Tensor], x: Tensor, n: int, *, iterations: int | None = None,
           converged: float | None = None) -> Tensor:
    """``y`` in ``[0, 1]`` with ``F(y) = x`` per query, from the gathered columns ``cs``
    (see `columns`) and fractions ``x`` ``(*batch, N)`` of the interval's length.

    Starts from the quintic Hermite inverse (see `columns`), then Newton steps on ``F``,
    each kept inside the bracket that the signs of ``F - x`` leave (a step that leaves it,
    or meets ``F' <= 0``, is a bisection); in an interval with a slow end the steps are
    Newton's on ``√F`` (or ``√(1 - F)``), which converge quadratically next to a zero of
    the speed, where those on ``F`` only halve the distance. Newton converges
    quadratically, so a query whose step is below ``converged`` (`converged_step`: by
    default ``sqrt(eps)/10``, after which it is at rounding level) stops; after
    `first_steps` steps for all (1 in float32, 2 in float64), those still moving go on
    alone (up to 64 more).
    ``iterations`` fixes the count instead (as under ``torch.compile``, where nothing is
    read back; there `_COMPILED_STEPS`).
    """
    start = cs[2 * n + 1: 2 * n + 6]
    y = start[-1]
    for c in reversed(start[:-1]):
        y = torch.addcmul(c, x, y)
    # A query at an end of its interval (x = 0 or 1) is that end: its bracket is the end
    # alone (floor and ceiling of x in [0, 1]), so no step moves it. (Next to a zero of the
    # speed a rounding of F(0) below 0 would otherwise send its Newton step out of [0, 1]
    # and its bisection half way across the interval.)
    lo, hi = torch.floor(x), torch.ceil(x)
    y = (y * x).clamp_(lo, hi)
    if iterations is not None or torch.compiler.is_compiling():
        for _ in range(_COMPILED_STEPS if iterations is None else iterations):
            y, lo, hi, _ = _newton_step(cs, x, y, lo, hi, n)
        return y
    # Intervals whose start took the cubic's limited slope (F' <= 1/3 at an end) may hold
    # a zero of the speed: their steps go by the square root from the first.
    slow = cs[2 * n + 6]
    if not bool(slow.any()):
        slow = None                                 # (the usual case: no steps by roots)
    for _ in range(first_steps(y.dtype)):
        y, lo, hi, step = _newton_step(cs, x, y, lo, hi, n, slow)
    # The few queries still moving (next to a zero speed, where Newton from above only
    # halves its distance at first, or where the start was poor) go on alone.
    small = converged_step(y.dtype, None) if converged is None else converged
    # (A query at an end of its interval does not go on: next to a zero speed its steps
    # would only chase F's rounding, and where it stands its s is already exact to it.)
    active = torch.nonzero(((step > small) & (x > 0) & (x < 1)).flatten()).squeeze(-1)
    if active.numel() == 0:
        return y
    flat = [c.flatten().index_select(0, active) for c in cs]
    ya, la, ha, xa = (v.flatten().index_select(0, active) for v in (y, lo, hi, x))
    moving = torch.ones_like(ya, dtype=torch.bool)
    slow = _slow_ends(flat, n)
    for _ in range(_MORE_STEPS):
        new, la, ha, step = _newton_step(flat, xa, ya, la, ha, n, slow)
        # Each query stops after its own last step (so that its result does not depend
        # on which others share its block).
        ya = torch.where(moving, new, ya)
        moving &= step > small
        if not bool(moving.any()):
            break
    return y.flatten().index_copy(0, active, ya).view_as(y)
