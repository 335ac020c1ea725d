"""A tolerance-driven table's first layout, from the complex zeros of its pieces' speed.

On a piece whose velocity ``v(y)`` is a polynomial, the speed ``‖v‖ = sqrt(v·v)`` is analytic
except at the zeros of ``v·v`` of odd order in the complex plane (branch points; a double
zero, as at an exact cusp, is none). How fast the degree ``n - 1`` interpolant of the speed on
an interval ``[a, b]`` converges is set by the nearest of them: with ``ρ`` the parameter of
the largest Bernstein ellipse (foci ``a``, ``b``) that excludes them all, its error falls as
``ρ^-n`` (as Chebyshev-series codes size their expansions). So an interval meets ``tol`` with
``n`` nodes where ``ρ ≥ ρ* ≈ tol^(-1/n)``, and the zeros say, before any speed is sampled,
how wide each interval may be.

A zero ``x + iy`` (``y ≥ 0``) lies outside the ellipse ``E_ρ*`` of the interval centred on
``t`` with half-width ``h`` exactly when ``h ≤ g(t) = sqrt((t - x)² + c²)/A``, with
``A = (ρ* + 1/ρ*)/2``, ``B = (ρ* - 1/ρ*)/2`` and ``c = A·y/B``. Equidistributing the density
``1/(2g)`` gives the layout: ``Φ(t) = (A/2)·asinh((t - x)/c)`` counts intervals, its inverse
``t = x + c·sinh(2Φ/A)`` places them (graded geometrically towards a near-real zero, equal
far from every zero), in closed form. Of a piece's zeros the one nearest ``t`` decides
(``g`` smallest); ``g_1² - g_2²`` is linear in ``t``, so a piece splits into at most two runs,
each ruled by one zero. The measurement that follows (`TableLayout._refine`) checks every
interval and splits those the prediction missed: this layout only saves the rounds.

The zeros have a closed form on cubic pieces in the plane (cubic Beziers and splines,
Hermite, Catmull-Rom and cubic B-spline curves in 2-D): their velocity is quadratic and
``v·v = (v_x + i·v_y)(v_x - i·v_y)``, whose zeros are those of the complex quadratic
``v_x + i·v_y`` and their conjugates. Other curves keep the sampled first layout (one
interval a piece, the first measurement predicting the parts): quadratic pieces (fonts)
have closed-form zeros too, but there this layout costs what the rounds it saves cost
(measured on the whole DejaVu Sans font); in 3-D ``v·v`` is a real quartic (a Newton
refinement of a projection's zeros was measured: see docs/how-it-works.md).
"""

from __future__ import annotations

import math

import torch

from .._math import cached

Tensor = torch.Tensor

# An interval's error is about K·ℓ·ρ^-n (ℓ its length; K the speed's size on the ellipse
# over its size on the interval, and the series' constant), K per node count: calibrated on
# the training benchmark's 1024 random 8-segment splines (at these values the first
# measurement meets the tolerance on all of them; float32's rounding asks for more), and
# checked on other random splines by tests/test_zero_layout.py; any other node count
# takes the larger. (16 nodes, a float64 table for few queries: at 2.0 the first
# measurement's largest error on those splines is 0.15 of its budget.)
_CALIBRATION = {16: 2.0, 12: 2.0, 8: 6.0}
_CALIBRATION_OTHER = 6.0
# A zero nearer the real axis than this fraction of its piece's width counts as this near
# (a near-cusp as close as that is graded down to it; `_DOUBLE` and closer is a cusp).
_NEAREST = 1e-6
# A zero at infinity (a degenerate leading coefficient), or one nearer the real axis than
# _DOUBLE (a double zero: no branch point), is put this far away (in units of its piece's
# width): it then asks for no interval.
_FAR = 1e15
_DOUBLE = 1e-6
# Next to a slow end the table holds an interval's estimated error to a fraction of its
# budget (`slow_safety`, a tenth): a piece with a cusp is asked for that, and this many
# times more (the speed's own zero there raises the series' constant; without it, the
# cubic [[0, 0], [1, 1], [0, 1], [1, 0]] misses by 1.3×).
_CUSP_EXTRA = 3.0
# At most this many intervals per run of a piece (two runs a piece): the rounds go on
# where a prediction would be larger.
_MOST_PER_RUN = 32


def _exp_asinh(u: Tensor) -> Tensor:
    """``e^asinh(u) = u + sqrt(u² + 1)``, in the form without cancellation for ``u < 0``."""
    root = torch.sqrt(torch.addcmul(torch.ones_like(u), u, u))
    return torch.where(u >= 0, u + root, 1 / (root - u))


def speed_zeros(q: Tensor) -> tuple[Tensor, Tensor, Tensor] | None:
    """Zeros of ``v·v`` of odd order (the speed's branch points) of the plane velocities
    ``q`` ``(2, *batch, P, 3)`` (quadratic, power form in each piece's ``y``, lowest first),
    as real parts ``x`` and distances ``y ≥ 0`` from the real axis, each ``(*batch, P, 2)``
    in ``y`` units, and whether a piece has a double zero on the real axis (a cusp),
    ``(*batch, P)``; ``None`` for other shapes (no closed form used).

    A zero on the real axis (within `_DOUBLE` of a piece's width) is a double one (an
    exact cusp, a control point on an end point: the speed is ``|y - x|`` times an analytic
    factor there), so are two equal ones (a straight piece: ``v = d·s(y)``, the speed
    ``|d|·|s(y)|``), and a zero at infinity (a degenerate leading coefficient) is none: all
    come out `_FAR` away, asking for no interval. (The table holds an interval next to a
    cusp to a tenth of its budget: `layout_from_zeros` asks its piece for that.)"""
    if q.shape[0] != 2 or q.shape[-1] != 3:
        return None
    q = q.to(torch.float64 if q.dtype == torch.float64 else torch.float32)
    x, y = _roots_of_complex_quadratic(q[0], q[1])
    finite = torch.isfinite(x) & torch.isfinite(y)
    # Two equal zeros (the roots of v_x + i·v_y conjugate, as on a straight piece, or
    # equal) are double zeros of v·v: no branch point either.
    (x1, x2), (y1, y2) = x.unbind(-1), y.unbind(-1)
    pair = ((x1 - x2).abs() + (y1 - y2).abs() <= _DOUBLE * (1 + x1.abs() + y1)).unsqueeze(-1)
    keep = finite & (y > _DOUBLE) & ~pair
    cusp = (finite & (y <= _DOUBLE) & (x > -_DOUBLE) & (x < 1 + _DOUBLE)).any(-1)
    return torch.where(keep, x, 0.5), torch.where(keep, y, _FAR), cusp


def _roots_of_complex_quadratic(re: Tensor, im: Tensor) -> tuple[Tensor, Tensor]:
    """Both roots of ``c0 + c1·y + c2·y²`` (``c_k = re[..., k] + i·im[..., k]``, the plane's
    ``v_x + i·v_y``) as real parts and distances from the real axis ``(..., 2)``.

    In real arithmetic (every operation correctly rounded, where a complex kernel may
    round differently in its vectorised and scalar loops: the layout must not depend on a
    curve's place in its batch). The stable pair: ``m = -(c1 ± sqrt(c1² - 4·c0·c2))/2``
    with the sign that makes ``|m|`` largest, roots ``m/c2`` and ``c0/m``."""
    (a0, a1, a2), (b0, b1, b2) = re.unbind(-1), im.unbind(-1)
    dr = a1 * a1 - b1 * b1 - 4 * (a0 * a2 - b0 * b2)
    di = 2 * a1 * b1 - 4 * (a0 * b2 + b0 * a2)
    size = torch.sqrt(dr * dr + di * di)
    # sqrt(dr + i·di) without cancellation: the larger part from its square, the other
    # from di = 2·re·im.
    big = torch.sqrt((size + dr.abs()) / 2)
    small = di / (2 * big)
    sign = torch.where(di >= 0, 1.0, -1.0).to(dr.dtype)
    sr = torch.where(dr >= 0, big, small.abs())
    si = torch.where(dr >= 0, small, sign * big)
    sr, si = torch.where(big > 0, sr, 0.0), torch.where(big > 0, si, 0.0)
    plus = a1 * sr + b1 * si >= 0
    mr = -0.5 * torch.where(plus, a1 + sr, a1 - sr)
    mi = -0.5 * torch.where(plus, b1 + si, b1 - si)

    def divide(pr, pi, qr, qi):
        d = qr * qr + qi * qi
        return (pr * qr + pi * qi) / d, (pi * qr - pr * qi) / d

    x1, y1 = divide(mr, mi, a2, b2)
    x2, y2 = divide(a0, b0, mr, mi)
    return torch.stack([x1, x2], -1), torch.stack([y1, y2], -1).abs()


def piece_lengths(q: Tensor, edges: Tensor) -> Tensor:
    """Each piece's length ``(*batch, P)``, roughly (Simpson's rule on the speeds at its
    ends and middle), from its velocity ``q`` ``(D, *batch, P, r)`` in its own ``y``."""
    ends = torch.stack([q[..., 0], q.sum(-1), torch.matmul(q, q.new_tensor(
        [0.5 ** k for k in range(q.shape[-1])]))], -1)
    v = torch.sqrt((ends * ends).sum(0))                        # (*batch, P, 3)
    w = (edges[..., 1:] - edges[..., :-1]).to(v.dtype)
    return w * torch.matmul(v, v.new_tensor([1 / 6, 1 / 6, 2 / 3]))


@cached(maxsize=16)
def _ladder(tol: float, nodes: int, margin: float, cusp_safety: float, dtype: torch.dtype,
            device: torch.device) -> tuple[Tensor, ...]:
    """The ellipse parameters a piece may be asked for, ``ρ_j = 1.5·1.05^j``, and for each
    the share ``ℓ_p/L`` up to which it suffices (``(J,)``, increasing), ``A/B`` ``(J,)`` and
    the powers ``r_j^k`` ``(J, _MOST_PER_RUN + 1)``, ``r_j = e^(2·asinh(1/A_j))``: Python floats,
    made once (the same bits on every call and device)."""
    K = _CALIBRATION.get(nodes, _CALIBRATION_OTHER)
    top = max(2.0, (cusp_safety * K / (margin * tol)) ** (1.0 / nodes))
    rhos = [1.5 * 1.05 ** j for j in range(1 + math.ceil(math.log(top / 1.5) / math.log(1.05)))]
    share = [r ** nodes * margin * tol / K for r in rhos]
    A = [(r + 1 / r) / 2 for r in rhos]
    ratio = [a / ((r - 1 / r) / 2) for a, r in zip(A, rhos, strict=True)]
    powers = [[math.exp(2 * math.asinh(1 / a)) ** k for k in range(_MOST_PER_RUN + 1)]
              for a in A]
    return tuple(torch.tensor(v, dtype=dtype, device=device) for v in (share, ratio, powers))


def layout_from_zeros(edges: Tensor, x: Tensor, y: Tensor, cusp: Tensor, lengths: Tensor,
                      tol: float, nodes: int, max_size: int, *, margin: float,
                      slow_safety: float) -> Tensor | None:
    """Knots ``(*batch, K + 1)`` of a ``"gauss"`` table's first layout (sorted, every edge
    among them; a curve needing fewer than the batch's widest gets free slots at ``t = 1``)
    from the pieces' ``edges`` ``(*batch, P + 1)``, their speed zeros and cusps
    (`speed_zeros`, in each piece's ``y``) and lengths (`piece_lengths`, ``(*batch, P)``).
    ``None`` where it would exceed ``max_size`` intervals.

    A piece's intervals must meet ``margin·tol·L`` (and ``sqrt(tol)`` of their own length,
    see `error_budget`; ``margin`` and ``slow_safety`` are the refinement's, 0.8 and 10):
    one with a share ``ℓ_p/L`` of the curve is asked for
    ``ρ^n ≥ K·max(margin·sqrt(tol), ℓ_p/L)/(margin·tol)``, rounded up to a rung of
    `_ladder`."""
    cusp_safety = _CUSP_EXTRA * slow_safety
    shares, ratios, powers = _ladder(tol, nodes, margin, cusp_safety, x.dtype, x.device)
    # L by a running sum: the same bits whatever free pieces pad a curve's row.
    L = torch.cumsum(lengths, -1)[..., -1:]
    share = (lengths / L).nan_to_num(1.0, 1.0, 1.0).clamp_min(margin * math.sqrt(tol))
    share = torch.where(cusp, cusp_safety * share, share)
    level = torch.searchsorted(shares, share.contiguous()).clamp_max(shares.shape[0] - 1)
    e = edges.to(x.dtype)
    lo, hi = e[..., :-1], e[..., 1:]
    w = hi - lo
    # Each zero in t: its real part and c = A·y/B (y floored, see _NEAREST).
    x1, x2 = torch.addcmul(lo.unsqueeze(-1), w.unsqueeze(-1), x).unbind(-1)
    c1, c2 = ((ratios[level] * w).unsqueeze(-1) * y.clamp_min(_NEAREST)).unbind(-1)
    # Two runs a piece, [lo, m] and [m, hi]: g_1² - g_2² = k + slope·t changes sign at m;
    # a run's nearest zero is the one with the smaller g at its midpoint.
    k = (x1 * x1 + c1 * c1) - (x2 * x2 + c2 * c2)
    slope = 2 * (x2 - x1)
    m = torch.minimum(torch.maximum((-k / slope).nan_to_num(2.0), lo), hi)
    starts, ends = torch.stack([lo, m], -1), torch.stack([m, hi], -1)
    first = torch.addcmul(k.unsqueeze(-1), slope.unsqueeze(-1), (starts + ends) / 2) < 0
    xr = torch.where(first, x1.unsqueeze(-1), x2.unsqueeze(-1)).flatten(-2)
    cr = torch.where(first, c1.unsqueeze(-1), c2.unsqueeze(-1)).flatten(-2)
    starts, ends = starts.flatten(-2), ends.flatten(-2)                # (*batch, 2P)
    level = level.unsqueeze(-1).expand(*level.shape, 2).flatten(-2)
    # Intervals per run, in E = e^asinh(u), u = (t - x)/c: Φ = (A/2)·ln E, so intervals of
    # ΔΦ = 1 are a geometric series E_k = E_a·r^k, r = e^(2/A), the last cut at the run's
    # end. (With r = e^(2·asinh(1/A)), a little less, every interval meets h ≤ g(centre)
    # exactly: an interval of ΔΦ = 1 is wider than 2g by a factor sinh(1/A)·A at the
    # zero's foot.) Only +, -, ×, ÷ and square roots (correctly rounded in every kernel) and
    # look-ups of made constants: a curve's knots in a batch are bitwise its knots alone.
    e_a, e_b = _exp_asinh((starts - xr) / cr), _exp_asinh((ends - xr) / cr)
    ratio = (e_b / e_a).nan_to_num(1.0, 1.0, 1.0)
    count = (powers[level] < ratio.unsqueeze(-1)).sum(-1).clamp(1, _MOST_PER_RUN)
    count = torch.where(ends > starts, count, 0)
    last = torch.cumsum(count, -1)
    total = last[..., -1:]
    width = int(total.max()) if total.numel() else 0
    if width > max_size or width == 0:
        return None
    # The j-th interval of a row: run i, its k-th of n; every run's values in one gather.
    j = torch.arange(width, device=edges.device).expand(*total.shape[:-1], width).contiguous()
    i = torch.searchsorted(last, j, right=True).clamp_max(count.shape[-1] - 1)
    kth = j - (torch.gather(last, -1, i) - torch.gather(count, -1, i))
    runs = torch.stack([starts, ends, xr, cr, e_a, level.to(starts.dtype)])
    a, b, xj, cj, ej, lj = torch.gather(runs, -1, i.unsqueeze(0).expand(6, *i.shape)).unbind(0)
    width_ = powers.shape[-1]
    e = ej * powers.view(-1)[lj.long() * width_ + kth.clamp_max(width_ - 1)]
    t = torch.where(kth > 0, torch.addcmul(xj, cj, (e - 1 / e) / 2), a)
    # (Rounding may put a graded knot a hair outside its run, fmin/fmax any NaN at its
    # run's end; free slots sit at t = 1.)
    t = torch.where(j < total, torch.fmax(torch.fmin(t, b), a), 1.0)
    return torch.cat([t, torch.ones_like(t[..., :1])], -1).to(edges.dtype)
