"""Data keyed by distance along a path, and markers with batched crossing queries.

[`DistanceKeyed`][torcharc.DistanceKeyed] interpolates values given at distances ``s_k`` (a roll
angle, a width, a colour, any tensor) at any distance; [`Markers`][torcharc.Markers] answers which
markers a follower passed between two frames, for a whole batch of followers and frames at once.
Both accept a ``period`` (the length ``L`` of a closed curve), after which they repeat.
"""

from __future__ import annotations

import torch

from .. import _interp1d as interp1d
from .._validation import as_float_tensor, broadcast_shapes, check_choice, check_finite

Tensor = torch.Tensor

__all__ = ["DistanceKeyed", "Markers"]

INTERPOLATIONS = ("linear", "step", "cubic")


def _floats(name: str, value, dtype=None, device=None) -> Tensor:
    device = None if isinstance(value, Tensor) else device
    out = as_float_tensor(name, value, dtype=dtype, device=device)
    check_finite(name, out)
    return out


def _period(period, like: Tensor) -> Tensor | None:
    if period is None:
        return None
    p = _floats("period", period, dtype=like.dtype, device=like.device)
    if bool((p <= 0).any()):
        raise ValueError(f"period must be > 0, got min {p.min().item():g}")
    return p


def _query(name: str, s, like: Tensor) -> tuple[Tensor, bool]:
    s = as_float_tensor(name, s, dtype=like.dtype,
                        device=None if isinstance(s, Tensor) else like.device)
    if s.device != like.device:
        raise ValueError(f"{name} is on {s.device} but the keys are on {like.device}")
    scalar = s.ndim == 0
    return (s.reshape(1) if scalar else s), scalar


class DistanceKeyed:
    """Values ``v_k`` given at distances ``s_k``, interpolated at any distance ``s``.

    Interpolation: ``"linear"``, ``"step"`` (the value of the last key at or before ``s``)
    or ``"cubic"`` (C1 cubic Hermite with Catmull-Rom slopes, the finite differences
    ``(v_{k+1} - v_{k-1}) / (s_{k+1} - s_{k-1})``; one-sided at open ends). Outside the
    keys an open path holds the end values; with ``period`` (a closed loop of that length)
    the keys repeat every ``period`` and the last key joins the first across the seam.
    Angles (roll) are interpolated as given: write them unwrapped.

    Args:
        distances: strictly increasing ``(K,)`` or ``(*batch, K)``; in ``[0, period)`` when
            periodic.
        values: ``(*batch, K, *value_shape)`` with ``value_dims`` trailing value dimensions.
        interpolation: ``"linear"``, ``"step"`` or ``"cubic"``.
        period: ``(*batch,)`` or a number, ``> 0``, or ``None`` for an open path.
        value_dims: number of trailing dimensions of ``values`` that form one value (0 for
            scalars, 1 for vectors such as colours).

    Raises:
        TypeError: non-floating tensors, a non-string ``interpolation``.
        ValueError: fewer than 1 key (2 for cubic), mismatched ``K``, non-increasing or
            out-of-period distances, NaN/Inf, ``period <= 0``, an unknown interpolation.

    Shape:
        - ``s``: ``(N,)`` or ``(*batch, N)``; returns ``(*batch, N, *value_shape)``.

    Example:
        >>> roll = DistanceKeyed(torch.tensor([0., 10.]), torch.tensor([0., 1.5]))
        >>> roll(torch.tensor([5.0]))
        tensor([0.7500])
    """

    def __init__(self, distances, values, *, interpolation: str = "linear", period=None,
                 value_dims: int = 0) -> None:
        self.interpolation = check_choice("interpolation", interpolation, INTERPOLATIONS)
        if isinstance(value_dims, bool) or not isinstance(value_dims, int) or value_dims < 0:
            raise TypeError(f"value_dims must be a non-negative int, got {value_dims!r}")
        d = _floats("distances", distances)
        v = _floats("values", values, dtype=d.dtype if not isinstance(values, Tensor) else None,
                    device=d.device)
        dtype = torch.promote_types(d.dtype, v.dtype)
        d, v = d.to(dtype), v.to(dtype)
        if d.ndim < 1 or v.ndim < 1 + value_dims:
            raise ValueError(f"distances must be (*batch, K) and values (*batch, K, *value_shape)"
                             f" with {value_dims} value dims; got {tuple(d.shape)} and "
                             f"{tuple(v.shape)}")
        k = d.shape[-1]
        kv = v.shape[v.ndim - 1 - value_dims]
        if kv != k:
            raise ValueError(f"distances has K = {k} keys but values has {kv} along its key "
                             f"dimension (shape {tuple(v.shape)}, value_dims = {value_dims})")
        minimum = 2 if interpolation == "cubic" else 1
        if k < minimum:
            raise ValueError(f"{interpolation} interpolation needs at least {minimum} keys, "
                             f"got K = {k}")
        if bool((torch.diff(d, dim=-1) <= 0).any()):
            raise ValueError("distances must be strictly increasing along the last dimension")
        self.period = _period(period, d)
        if self.period is not None:
            p = self.period[..., None]
            if bool((d < 0).any()) or bool((d >= p).any()):
                raise ValueError("with a period, distances must lie in [0, period)")
        self.value_shape = v.shape[v.ndim - value_dims:] if value_dims else torch.Size()
        self.distances = d
        lead = v.shape[:v.ndim - value_dims]
        self.values = v.reshape(*lead, -1) if value_dims else v[..., None]   # (*vb, K, C)

    def _keys(self) -> tuple[Tensor, Tensor]:
        """Keys extended across the seam when periodic: ``(*b, K')`` and ``(*b, K', C)``."""
        d, v = self.distances, self.values
        if self.period is None:
            return d, v
        batch = broadcast_shapes(d.shape[:-1], v.shape[:-2], self.period.shape)
        d = d.expand(*batch, d.shape[-1])
        v = v.expand(*batch, *v.shape[-2:])
        p = self.period.expand(batch)[..., None]
        pad = 2 if self.interpolation == "cubic" else 1
        d = torch.cat([d[..., -pad:] - p, d, d[..., :pad] + p], dim=-1)
        v = torch.cat([v[..., -pad:, :], v, v[..., :pad, :]], dim=-2)
        return d, v

    def __call__(self, s) -> Tensor:
        """Interpolated values at distances ``s``, ``(*batch, N, *value_shape)``."""
        s, scalar = _query("s", s, self.distances)
        if self.period is not None:
            s = torch.remainder(s, self.period[..., None])
        d, v = self._keys()
        if self.interpolation == "step" or d.shape[-1] == 1:
            out = interp1d.step(d, v, s)
        elif self.interpolation == "linear":
            out = interp1d.linear(d, v, s)
        else:
            out = interp1d.hermite(d, v, interp1d.central_slopes(d, v), s)
        batch = broadcast_shapes(d.shape[:-1], v.shape[:-2], s.shape[:-1])
        out = out.expand(*batch, *out.shape[-2:])
        out = out.reshape(*out.shape[:-1], *self.value_shape)
        return out.select(out.ndim - 1 - len(self.value_shape), 0) if scalar else out


class Markers:
    """Named distances along a path, with batched queries of which ones a follower passed.

    A follower moving from ``s_from`` to ``s_to`` crosses the marker at ``m`` when ``m``
    lies in the half-open interval ``(s_from, s_to]`` (forward, counted ``+1``) or
    ``[s_to, s_from)`` (backward, ``-1``): arriving exactly on a marker counts, leaving it
    does not, so consecutive frames never count a marker twice. With ``period`` ``P`` (a
    closed loop) marker ``m`` stands at every ``m + kP`` and a query on *unwrapped*
    distances counts each pass (forward ``floor((s_to - m)/P) - floor((s_from - m)/P)``).

    Args:
        distances: ``(M,)`` or ``(*batch, M)`` marker distances.
        names: optional ``M`` names (strings), e.g. for events and export.
        period: ``(*batch,)`` or a number ``> 0``, or ``None``.

    Raises:
        TypeError: non-floating tensors, names that are not strings.
        ValueError: no markers, NaN/Inf, a names list of the wrong length, ``period <= 0``.

    Shape:
        - ``s_from``, ``s_to``: ``(*batch, F)`` (or ``(F,)``); returns ``(*batch, F, M)``.
    """

    def __init__(self, distances, names=None, *, period=None) -> None:
        self.distances = _floats("distances", distances)
        if self.distances.ndim < 1 or self.distances.shape[-1] < 1:
            raise ValueError(f"distances must have shape (*batch, M) with M >= 1, got "
                             f"{tuple(self.distances.shape)}")
        m = self.distances.shape[-1]
        if names is not None:
            names = list(names)
            if not all(isinstance(n, str) for n in names):
                raise TypeError("names must be strings")
            if len(names) != m:
                raise ValueError(f"names has {len(names)} entries but there are {m} markers")
        self.names = names
        self.period = _period(period, self.distances)

    def __len__(self) -> int:
        return self.distances.shape[-1]

    def crossings(self, s_from, s_to) -> Tensor:
        """Signed number of passes of each marker between ``s_from`` and ``s_to``.

        Returns:
            ``(*batch, F, M)`` integer tensor: ``+k`` forward, ``-k`` backward, 0 none.
        """
        a, _ = _query("s_from", s_from, self.distances)
        b, _ = _query("s_to", s_to, self.distances)
        a, b = torch.broadcast_tensors(a, b)
        m = self.distances[..., None, :]                                # (*mb, 1, M)
        a, b = a.detach()[..., None], b.detach()[..., None]            # (*batch, F, 1)
        forward = b >= a
        if self.period is None:
            ahead = (m <= b).long() - (m <= a).long()             # m in (a, b]
            back = (m < b).long() - (m < a).long()                # -[m in [b, a)]
            return torch.where(forward, ahead, back)
        p = self.period[..., None, None]
        ahead = torch.floor((b - m) / p) - torch.floor((a - m) / p)
        back = torch.ceil((b - m) / p) - torch.ceil((a - m) / p)
        return torch.where(forward, ahead, back).long()

    def crossed(self, s_from, s_to) -> Tensor:
        """Boolean ``(*batch, F, M)``: whether each marker was passed (either way)."""
        return self.crossings(s_from, s_to) != 0

    def along(self, s) -> Tensor:
        """Crossings between consecutive frames of distances ``s`` ``(*batch, F)``.

        Returns:
            ``(*batch, F - 1, M)``: entry ``f`` covers frames ``f -> f + 1``.
        """
        s, _ = _query("s", s, self.distances)
        return self.crossings(s[..., :-1], s[..., 1:])

    def events(self, s) -> list[dict]:
        """Every crossing along ``s`` ``(*batch, F)`` as a list of dicts sorted by frame.

        Each event has ``frame`` (the frame at which the marker has been passed), ``batch``
        (index tuple), ``marker`` (index), ``name`` (or ``None``) and ``count`` (signed).
        """
        counts = self.along(s)
        idx = torch.nonzero(counts, as_tuple=False).tolist()
        out = []
        for row in idx:
            *batch, frame, marker = row
            out.append({
                "frame": frame + 1,
                "batch": tuple(batch),
                "marker": marker,
                "name": self.names[marker] if self.names else None,
                "count": int(counts[tuple(row)]),
            })
        out.sort(key=lambda e: (e["frame"], e["batch"], e["marker"]))
        return out
