"""Split a curve into smooth pieces: its breakpoints plus interior slow points (cusps).

Between pieces the speed may jump (segment joints) or have a kink (a cusp, where
``P'(t) = 0`` and ``‖P'‖`` behaves like ``|t - t0|``). Polynomial quadrature and
interpolation converge slowly across either, so every arc-length method works piece by piece.
"""

from __future__ import annotations

import torch

from .._math import safe_norm
from .gauss import inside, polynomial_speeds, speed_at_intervals

Tensor = torch.Tensor

# A piece is split at its slowest interior point when that speed is below this fraction of the
# piece's fastest sampled speed: cusps (speed 0) and sharp slow turns, where |P'| has a kink or
# nearly so. Above it the speed is smooth enough for Gauss–Legendre on the whole piece.
SLOW_FRACTION = 0.05
_SAMPLES = 16
_NEWTON_STEPS = 12
_SPLIT_ROUNDS = 3
_COMPILED_SPLIT_ROUNDS = 2


def curve_breakpoints(curve) -> Tensor:
    """The curve's breakpoints expanded to ``(*batch, K + 1)``."""
    b = curve.breakpoints
    return b.expand(*curve.batch_shape, b.shape[-1]) if b.ndim == 1 else b


def piece_grid(edges: Tensor, per_piece: int) -> Tensor:
    """``per_piece`` equal steps in ``t`` inside every piece, every edge included.

    The one grid over a curve's pieces that tables, losses, frames, closest-point search and
    the command line all start from. ``edges`` may be shared ``(P + 1,)`` (the grid stays
    shared, which evaluates faster) or batched ``(*batch, P + 1)``.

    Shape:
        - ``edges``: ``(..., P + 1)``, sorted.
        - returns: ``(..., P·per_piece + 1)``, sorted, ``edges`` at every ``per_piece``-th entry.
    """
    lo, hi = edges[..., :-1], edges[..., 1:]
    frac = torch.arange(per_piece, dtype=edges.dtype, device=edges.device) / per_piece
    inner = (lo.unsqueeze(-1) + (hi - lo).unsqueeze(-1) * frac).flatten(-2)
    return torch.cat([inner, edges[..., -1:]], dim=-1)


@torch.no_grad()
def piece_edges(curve, split_slow: bool = True) -> Tensor:
    """Edges of the curve's smooth pieces, ``(*batch, P + 1)``, sorted, from 0 to 1.

    Starts from [`Curve.breakpoints`][torcharc.Curve.breakpoints]; with ``split_slow`` each piece
    is split at its interior speed minimum (located by safeguarded Newton on
    ``d/dt ‖P'‖² / 2 = P'·P'' = 0`` from the slowest local minimum of 16 samples) when that
    speed is below ``SLOW_FRACTION`` of the piece's fastest sample; the new pieces are searched
    again (a cubic can have two cusps). Where every piece's velocity is quadratic (cubic
    pieces) all its slow minima are found in one pass instead
    (`_Polynomials.slow_minima_of_quadratic`). Curves of a batch that need no split get a
    zero-width piece instead, so every curve has the same count. Under ``torch.compile``
    nothing is read back: every piece is split (at its start where it needs no split), so
    the count is ``4P + 1`` (two rounds; ``3P + 1`` for cubic pieces) whatever the curves (a
    one-graph, fixed-shape table layout). Edges carry no gradient (they are positions of
    knots, not values).
    """
    edges = curve_breakpoints(curve).detach()
    if not split_slow or edges.numel() == 0:
        return edges
    # Under torch.compile nothing is read back: every piece of a round is split (at its
    # start where it needs no split: a zero-width piece), so the edges' count follows from
    # the shapes alone, ``2^rounds·P + 1``, and two rounds find a cubic's two cusps.
    fixed = torch.compiler.is_compiling()
    poly = _Polynomials.of(curve, edges[..., :-1], edges[..., 1:])
    if poly is not None and poly.q.shape[-1] == 3:
        return _split_at(edges, *poly.slow_minima_of_quadratic(fixed), fixed)
    rounds = _COMPILED_SPLIT_ROUNDS if fixed else _SPLIT_ROUNDS
    # The pieces of a split are searched again (a cubic can reverse, have a cusp, twice),
    # and only they: a piece without a slow point keeps none when its neighbour is split.
    lo, hi, found = edges[..., :-1], edges[..., 1:], []
    for round_ in range(rounds):
        x = _slow_points(curve, lo, hi, fixed, poly if round_ == 0 else None)
        if x is None:
            break
        found.append(x)
        split = x > lo
        a, b = lo, hi
        if not fixed:
            count = int(split.sum(-1).max())
            pick = torch.argsort((~split).to(torch.int8), dim=-1, stable=True)[..., :count]
            a, b, x, split = (torch.gather(y, -1, pick) for y in (lo, hi, x, split))
        # A row with fewer splits than the batch's most pads with zero-width pieces.
        b = torch.where(split, b, a)
        x = torch.where(split, x, a)
        lo, hi = torch.cat([a, x], -1), torch.cat([x, b], -1)
    if not found:
        return edges
    return torch.sort(torch.cat([edges, *found], dim=-1), dim=-1).values


def _split_at(edges: Tensor, x: Tensor, slow: Tensor, fixed: bool = False) -> Tensor:
    """``edges`` ``(*batch, P + 1)`` with the points ``x`` ``(*batch, M)`` (``M = 2P``, two
    per piece) added where ``slow``. A row with fewer than the batch's most pads with
    zero-width pieces at its pieces' starts; ``fixed``: every point is added (the count
    follows from the shapes alone)."""
    count = None if fixed else int(slow.sum(-1).max())
    if count == 0:
        return edges
    start = edges[..., :-1].repeat_interleave(x.shape[-1] // (edges.shape[-1] - 1), -1)
    if not fixed:
        pick = torch.argsort((~slow).to(torch.int8), dim=-1, stable=True)[..., :count]
        x, slow, start = (torch.gather(y, -1, pick) for y in (x, slow, start))
    x = torch.where(slow, x, start)
    return torch.sort(torch.cat([edges, x], dim=-1), dim=-1).values


def _slow_points(curve, lo: Tensor, hi: Tensor, fixed: bool = False,
                 poly: _Polynomials | None = None) -> Tensor | None:
    """One split point per piece ``[lo, hi]`` (each ``(*batch, P)``, in any order; a piece's
    start where it needs none), or ``None`` if no piece of the batch needs one. ``fixed``
    (under ``torch.compile``): nothing read back, every candidate takes every Newton step,
    and the points are returned even where none is needed. ``poly``: the pieces'
    `_Polynomials`, if made (else made here)."""
    frac = torch.linspace(0.0, 1.0, _SAMPLES + 2, dtype=lo.dtype, device=lo.device)
    grid = lo.unsqueeze(-1) + (hi - lo).unsqueeze(-1) * frac           # (*batch, P, S+2)
    grid = torch.cat([grid[..., :-1], inside(lo, hi).unsqueeze(-1)], -1)
    lead = grid.shape[:-2]
    poly = _Polynomials.of(curve, lo, hi) if poly is None else poly
    if poly is not None and poly.q.shape[-1] <= 2:
        return poly.slowest_of_linear(fixed)
    # The speeds at the grid, each piece's last from inside it (as `grid` holds it), and
    # (1/2) d|P'|^2/dt = P'·P'' at both ends of every piece.
    if poly is None:
        speed = speed_at_intervals(curve, lo, hi, frac)
        ends = torch.stack([grid[..., 0], grid[..., -1]], -1)
        _, d1, d2 = curve.derivatives(ends.reshape(*lead, -1), 2)
        rise = (d1 * d2).sum(-1).reshape(ends.shape)
    else:
        speed = poly.speed_at(frac)
        rise = poly.rise_at_ends()
    vmax = speed.amax(-1)
    # Candidates: interior samples below both neighbours, and an end from which the speed
    # falls into the piece and rises again before the next sample (a minimum between them;
    # a speed that falls towards an end is no kink: the piece already ends there).
    mid = speed[..., 1:-1]
    local = (mid <= speed[..., :-2]) & (mid <= speed[..., 2:])
    first = (rise[..., 0] < 0) & (speed[..., 1] >= speed[..., 0])
    last = (rise[..., 1] > 0) & (speed[..., -2] >= speed[..., -1])
    vmin, i = torch.where(local, mid, torch.full_like(mid, torch.inf)).min(-1)
    i = i + 1
    # An interior minimum sampled above four times the threshold hides none below it (a
    # cusp between samples leaves them ~6 % of the fastest): it is not searched.
    live = (hi > lo).unsqueeze(-1)
    n = grid.shape[-1]
    # Three searches per piece, side by side: the slowest interior local minimum and each
    # flagged end, each from its sample, bracketed by the samples next to it.
    start = torch.stack([i, torch.zeros_like(i), torch.full_like(i, n - 1)], -1)
    search = torch.stack([vmin < 4 * SLOW_FRACTION * vmax, first, last], -1) & live
    if not fixed and not bool(search.any()):
        return None
    vmax = vmax.unsqueeze(-1)
    a = torch.gather(grid, -1, (start - 1).clamp(0, n - 1))
    b = torch.gather(grid, -1, (start + 1).clamp(0, n - 1))
    x = torch.gather(grid, -1, start)
    shape = x.shape
    a, b, x = (y.reshape(*lead, -1) for y in (a, b, x))
    idle = ~search.reshape(*lead, -1)
    eps = torch.finfo(x.dtype).eps
    # Only the searched candidates iterate (as many per curve as its row has most): on a
    # long spline few pieces have a slow point, and the search was most of a table's build.
    full_x, pick = x, None
    piece = every_piece = _all_pieces(lo, lead)
    count = idle.shape[-1] if fixed else int((~idle).sum(-1).max())
    if count < idle.shape[-1] // 2:
        pick = torch.argsort(idle.to(torch.int8), dim=-1, stable=True)[..., :max(count, 1)]
        a, b, x, idle, piece = (torch.gather(y, -1, pick) for y in (a, b, x, idle, piece))
    searched = None if poly is None else poly.at_pieces(piece)
    for _ in range(_NEWTON_STEPS):
        if searched is None:
            _, d1, d2, d3 = curve.derivatives(x, 3)
            g = (d1 * d2).sum(-1)                                       # (1/2) d|P'|^2/dt
            dg = (d2 * d2).sum(-1) + (d1 * d3).sum(-1)
        else:
            g, dg = searched.rise_and_slope(x)
        a = torch.where(g < 0, x, a)
        b = torch.where(g > 0, x, b)
        step = torch.where(dg > 0, g / torch.where(dg > 0, dg, torch.ones_like(dg)),
                           torch.zeros_like(g))
        newton = x - step
        ok = (dg > 0) & (newton >= a) & (newton <= b)     # converged: newton == a or b
        new_x = torch.where(ok, newton, 0.5 * (a + b))
        settled = (new_x - x).abs() <= 4 * eps * x.abs().clamp_min(1.0)
        x = new_x
        if not fixed and bool((settled | idle).all()):
            break
    if pick is not None:
        x = full_x.scatter(-1, pick, x)
    # A cusp between two samples shows only after the search (the samples next to it can be
    # 6 % of the fastest): judge the minima found. One at the piece's end is no kink.
    if poly is None:
        v_x = safe_norm(curve.velocity(x)).reshape(shape)
    else:
        v_x = poly.at_pieces(every_piece).speed_of(x).reshape(shape)
    x = x.reshape(shape)
    interior = _interior(x, lo.unsqueeze(-1), hi.unsqueeze(-1))
    slow = (v_x < SLOW_FRACTION * vmax) & search & interior
    if not fixed and not bool(slow.any()):
        return None
    # The slowest of them splits the piece this round (the pieces are searched again).
    pick = torch.where(slow, v_x, torch.full_like(v_x, torch.inf)).argmin(-1, keepdim=True)
    found = slow.any(-1)
    return torch.where(found, torch.gather(x, -1, pick).squeeze(-1), lo)


def _interior(x: Tensor, lo: Tensor, hi: Tensor) -> Tensor:
    """Whether the minima ``x`` lie inside their pieces ``[lo, hi]``: one this close to a
    piece's end is that end (also the split of an earlier round, up to its rounding:
    float32 resolves t to ~6e-8, far above 1e-9 of a piece)."""
    margin = (1e-9 * (hi - lo)).clamp_min(16 * torch.finfo(x.dtype).eps)
    return (x - lo > margin) & (hi - x > margin)


def _all_pieces(lo: Tensor, lead) -> Tensor:
    """Each candidate's piece, three candidates per piece, ``(*batch, 3P)``."""
    return torch.arange(lo.shape[-1], device=lo.device).repeat_interleave(3).expand(*lead, -1)


class _Polynomials:
    """The velocity of every piece as a polynomial in the piece's own parameter ``y``
    (``t = lo + w·y``): the slow-point search's samples, end slopes and Newton steps from
    Horner evaluations of small tensors instead of evaluations of the curve."""

    def __init__(self, q: Tensor, lo: Tensor, w: Tensor) -> None:
        self.q, self.lo, self.w = q, lo, w            # (D, *batch, C, r), (*batch, C) twice

    @classmethod
    def of(cls, curve, lo: Tensor, hi: Tensor) -> _Polynomials | None:
        q = curve._search_polynomial(lo, hi)
        return None if q is None else cls(q, lo, hi - lo)

    def at_pieces(self, piece: Tensor) -> _Polynomials:
        """The polynomials of the pieces ``piece`` ``(*batch, C)`` (an index per candidate)."""
        D, r = self.q.shape[0], self.q.shape[-1]
        index = piece.unsqueeze(-1).expand(D, *piece.shape, r)
        return _Polynomials(torch.gather(self.q, -2, index), torch.gather(self.lo, -1, piece),
                            torch.gather(self.w, -1, piece))

    def speed_at(self, y: Tensor) -> Tensor:
        """Speed at the shared local parameters ``y`` ``(n,)``: ``(*batch, C, n)``."""
        return polynomial_speeds(self.q, y)

    def rise_at_ends(self) -> Tensor:
        """``v·dv/dy`` (``v`` the velocity) at ``y = 0`` and ``y = 1``, ``(*batch, C, 2)``:
        the sign of the speed's slope there."""
        k = torch.arange(self.q.shape[-1], dtype=self.q.dtype, device=self.q.device)
        if self.q.shape[-1] > 1:
            start = (self.q[..., 0] * self.q[..., 1]).sum(0)
        else:
            start = torch.zeros_like(self.lo)
        end = (self.q.sum(-1) * (self.q * k).sum(-1)).sum(0)
        return torch.stack([start, end], -1)

    def slowest_of_linear(self, fixed: bool) -> Tensor | None:
        """`_slow_points` where every velocity is linear in ``y`` (lines and quadratic
        Bezier pieces), in closed form: ``‖q0 + q1·y‖²`` is a convex quadratic, fastest at
        an end, slowest at ``y* = -q0·q1/‖q1‖²``, where the search's Newton step lands
        in one step from anywhere (no samples needed to find or to judge it)."""
        q0 = self.q[..., 0]
        q1 = self.q[..., 1] if self.q.shape[-1] > 1 else torch.zeros_like(q0)
        a, b = (q1 * q1).sum(0), (q0 * q1).sum(0)
        y = torch.where(a > 0, -b / torch.where(a > 0, a, torch.ones_like(a)),
                        torch.zeros_like(a))
        vmax = torch.maximum(safe_norm(q0, dim=0), safe_norm(q0 + q1, dim=0))
        v_y = safe_norm(q0 + q1 * y, dim=0)
        x = self.lo + self.w * y
        slow = _interior(x, self.lo, self.lo + self.w) & (v_y < SLOW_FRACTION * vmax)
        if not fixed and not bool(slow.any()):
            return None
        return torch.where(slow, x, self.lo)

    def slow_minima_of_quadratic(self, fixed: bool = False) -> tuple[Tensor, Tensor]:
        """`piece_edges`' split points where every velocity is quadratic in ``y`` (cubic
        Bezier pieces, Hermite and Catmull-Rom segments, cubic B-spline spans): every slow
        local speed minimum of every piece, in one pass instead of rounds of searches.

        ``g = v·v'`` (``v = q0 + q1·y + q2·y²``) is a cubic with leading coefficient
        ``2‖q2‖² >= 0``; a speed minimum is a root where ``g`` rises. ``g`` rises left of its
        first stationary point ``r1`` (concave there: left of its inflection) and right of
        its second ``r2`` (convex there), so a piece has at most two minima, one in
        ``[0, r1]`` and one in ``[r2, 1]``, and Newton's method started from the bracket's
        outer side (``g < 0``, resp. ``g > 0``: from the sample nearest the root there)
        approaches each monotonically, never leaving it. A minimum is slow, as `_slow_points`
        judges, when its speed is under ``SLOW_FRACTION`` of the piece's fastest sample;
        pieces whose samples all stay above four times that (a cusp between samples leaves
        them ~6 % of the fastest) are not searched. Returns the minima in ``t``
        ``(*batch, 2P)`` and whether each splits its piece ``(*batch, 2P)``. ``fixed`` (under
        ``torch.compile``): nothing read back, every Newton step taken."""
        frac = torch.linspace(0.0, 1.0, _SAMPLES + 2, dtype=self.q.dtype,
                              device=self.q.device)
        speed = self.speed_at(frac)                                      # (*batch, P, S)
        vmax = speed.amax(-1, keepdim=True)
        near = speed.amin(-1, keepdim=True) < 4 * SLOW_FRACTION * vmax

        def nothing():
            shape = (*self.lo.shape, 2)
            return (self.lo.unsqueeze(-1).expand(shape).flatten(-2),
                    torch.zeros(shape, dtype=torch.bool, device=self.lo.device).flatten(-2))

        if not fixed and not bool(near.any()):
            return nothing()
        q0, q1, q2 = self.q.unbind(-1)                                   # (D, *batch, P)
        c0, c1 = (q0 * q1).sum(0), (q1 * q1).sum(0) + 2 * (q0 * q2).sum(0)
        c2, c3 = 3 * (q1 * q2).sum(0), 2 * (q2 * q2).sum(0)
        # The stationary points of g, roots of 3·c3·y² + 2·c2·y + c1 (in the stable form);
        # none real (g rises everywhere): both brackets meet at the inflection. Without
        # q2, g = c0 + c1·y is a line, whose root Newton finds from y = 0 at once.
        disc = c2 * c2 - 3 * c1 * c3
        cubic = c3 > 0
        one = torch.ones_like(c3)
        safe3 = torch.where(cubic, c3, one)
        root = torch.sqrt(disc.clamp_min(0))
        big = -(c2 + torch.where(c2 < 0, -root, root))
        ra = torch.where(cubic, big / (3 * safe3), one)
        rb = torch.where(big != 0, c1 / torch.where(big != 0, big, one), ra)
        real = disc >= 0
        inflection = -c2 / (3 * safe3)
        r1 = torch.where(real, torch.minimum(ra, rb), inflection)
        r2 = torch.where(real, torch.maximum(ra, rb), inflection)
        r1 = torch.where(cubic, r1, one).clamp(0, 1)
        r2 = torch.where(cubic, r2, one).clamp(0, 1)
        c = torch.stack([c0, c1, c2, c3], -1).unsqueeze(-2)              # (*batch, P, 1, 4)
        c0, c1, c2, c3 = c.unbind(-1)
        dc2, dc3 = 2 * c2, 3 * c3

        def rise(y):
            return torch.addcmul(c0, torch.addcmul(c1, torch.addcmul(c2, c3, y), y), y)

        lo = torch.stack([torch.zeros_like(r2), r2], -1)                 # (*batch, P, 2)
        hi = torch.stack([r1, torch.ones_like(r1)], -1)
        g_hi = rise(hi)
        # (A root where the brackets meet, at the inflection, is the first's.)
        ends = torch.stack([g_hi[..., 0] >= 0, g_hi[..., 1] > 0], -1)
        found = (rise(lo) < 0) & ends & (hi > lo) & near
        if not fixed and not bool(found.any()):
            return nothing()
        # Newton starts from the sample nearest the root on the bracket's outer side
        # (the last with g < 0 in the first, the first with g > 0 in the second).
        g = rise(frac)                                                   # (*batch, P, S)
        first = torch.where((frac <= hi[..., :1]) & (g < 0), frac, 0.0).amax(-1)
        second = torch.where((frac >= lo[..., 1:]) & (g > 0), frac, 1.0).amin(-1)
        y = torch.stack([first, second], -1)
        tiny, eps = torch.finfo(y.dtype).tiny, torch.finfo(y.dtype).eps
        # An iterate stays where it first settles: a curve's minima do not depend on how
        # long the batch's others take (nor on the loop under torch.compile).
        done = ~found
        for _ in range(_NEWTON_STEPS):
            slope = torch.addcmul(c1, torch.addcmul(dc2, dc3, y), y)
            new_y = (y - rise(y) / slope.clamp_min(tiny)).clamp(lo, hi)
            y, done = torch.where(done, y, new_y), done | ((new_y - y).abs() <= 4 * eps)
            if not fixed and bool(done.all()):
                break
        q = self.q.unsqueeze(-2)
        v_y = safe_norm(torch.addcmul(q[..., 0], y, torch.addcmul(q[..., 1], y, q[..., 2])),
                        dim=0)
        start, width = self.lo.unsqueeze(-1), self.w.unsqueeze(-1)
        x = start + width * y
        slow = found & (v_y < SLOW_FRACTION * vmax) & _interior(x, start, start + width)
        return x.flatten(-2), slow.flatten(-2)

    def _local(self, x: Tensor) -> Tensor:
        live = self.w > 0
        return torch.where(live, (x - self.lo) / torch.where(live, self.w, 1.0), 0.0)

    def _values(self, y: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """The velocity and its first two derivatives in ``y`` at per-candidate ``y``
        ``(*batch, C)``, each ``(D, *batch, C)``, by one Horner pass."""
        q = self.q.unbind(-1)
        p, dp, ddp = q[-1], torch.zeros_like(q[-1]), torch.zeros_like(q[-1])
        for c in reversed(q[:-1]):
            ddp = torch.addcmul(2 * dp, ddp, y)
            dp = torch.addcmul(p, dp, y)
            p = torch.addcmul(c, p, y)
        return p, dp, ddp

    def rise_and_slope(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """``g = P'·P''`` and its derivative ``dg/dt`` at ``x`` (in ``t``), each
        ``(*batch, C)``: the slow-point search's Newton step is ``g/dg``."""
        p, dp, ddp = self._values(self._local(x))
        inv = torch.where(self.w > 0, 1 / torch.where(self.w > 0, self.w, 1.0), 0.0)
        g = (p * dp).sum(0) * inv
        dg = ((dp * dp).sum(0) + (p * ddp).sum(0)) * inv * inv
        return g, dg

    def speed_of(self, x: Tensor) -> Tensor:
        """Speed at ``x`` (in ``t``), ``(*batch, C)``."""
        return safe_norm(self._values(self._local(x))[0], dim=0)
