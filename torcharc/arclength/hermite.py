"""The cubic Hermite (and linear) interpolants of a table interval, in power form.

On an interval ``[t_k, t_{k+1}]`` with lengths ``s_k`` and end speeds ``v``, ``t(s)`` is the
cubic Hermite interpolant with end slopes ``dt/ds = 1/v``, limited to three times the
secant (Fritsch–Carlson: monotone, also next to a cusp where ``1/v = ∞``), and ``s(t)`` the
one with slopes ``v``. `hermite_columns` packs either into the lookup's columns.
"""

from __future__ import annotations

import torch

Tensor = torch.Tensor


def slope_ratios(h: Tensor, dt: Tensor, v0: Tensor, v1: Tensor) -> tuple[Tensor, Tensor]:
    """``r = h·m / Δt`` at both ends, ``m = 1 / max(v, secant/3)``: the Fritsch–Carlson-limited
    slopes of ``t(s)`` relative to the secant."""
    secant = h / torch.where(dt > 0, dt, torch.ones_like(dt))
    floor = secant / 3
    # (Where secant = 0 the ratio is 0; it is then multiplied by Δt = 0 or by h = 0.)
    return tuple(secant / torch.maximum(v, floor).clamp_min(torch.finfo(h.dtype).tiny)
                 for v in (v0, v1))


def hermite_t_of_s(s0, s1, t0, t1, v0, v1, linear: bool) -> Tensor:
    """Power-form coefficients ``(c0, c1, c2, c3)`` of ``t(x)``, ``x = (s - s0)/(s1 - s0)``."""
    dt = t1 - t0
    zero = torch.zeros_like(dt)
    if linear:
        return torch.stack([t0, dt, zero, zero], dim=-1)
    r0, r1 = slope_ratios(s1 - s0, dt, v0, v1)
    return torch.stack([t0, dt * r0, dt * (3 - 2 * r0 - r1), dt * (r0 + r1 - 2)], dim=-1)


def hermite_s_of_t(s0, s1, t0, t1, v0, v1, linear: bool) -> Tensor:
    """Power-form coefficients of ``s(y)``, ``y = (t - t0)/(t1 - t0)``."""
    dt = t1 - t0
    h = s1 - s0
    zero = torch.zeros_like(dt)
    if linear:
        return torch.stack([s0, h, zero, zero], dim=-1)
    a, b = dt * v0, dt * v1
    return torch.stack([s0, a, 3 * h - 2 * a - b, a + b - 2 * h], dim=-1)


def hermite_columns(keys: Tensor, coef: Tensor, linear: bool) -> Tensor:
    """Lookup columns ``(start, c0, c1/w, c2/w², c3/w³)`` (``(start, c0, c1/w)`` when
    ``linear``), stacked ``(columns, *batch, I)``, from power-form coefficients in
    ``y = (key - start)/w``. Built without gradients (lookups take theirs elsewhere).

    An interval so narrow that ``c_k/w^k`` overflows (``w`` below ~1e-13 of the keys' scale
    in float32) is interpolated linearly, and one whose ``1/w`` overflows (or ``w = 0``)
    gives the constant ``c0``: every column is finite.
    """
    with torch.no_grad():
        w = keys[..., 1:] - keys[..., :-1]
        c0, c1, c2, c3 = coef.unbind(-1)
        inv = 1 / w
        inv = torch.where((w > 0) & torch.isfinite(inv), inv, torch.zeros_like(inv))
        a1 = c1 * inv
        if linear:
            a1 = torch.where(torch.isfinite(a1), a1, torch.zeros_like(a1))
            return torch.stack([keys[..., :-1], c0, a1])
        a2 = c2 * inv * inv
        a3 = c3 * inv * inv * inv
        cubic = torch.isfinite(a1) & torch.isfinite(a2) & torch.isfinite(a3)
        line = (c1 + c2 + c3) * inv                     # the change over the interval, per w
        line = torch.where(torch.isfinite(line), line, torch.zeros_like(line))
        zero = torch.zeros_like(a1)
        return torch.stack([keys[..., :-1], c0, torch.where(cubic, a1, line),
                            torch.where(cubic, a2, zero), torch.where(cubic, a3, zero)])
