"""Batched animation: B curves × F frames of positions, tangents and orientations in one call."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import torch

from .. import methods as M
from .._math import safe_norm
from .._validation import as_float_tensor, broadcast_shapes, check_choice, check_positive_int
from ..arclength.table import ArcLengthTable
from ..curves.base import Curve
from ..curves.catmull_rom import CatmullRom
from ..entry import inverse, prepare
from ..geometry.frames import Frame, frenet_frame, rotation_minimizing_frame, up_frame
from ..geometry.rotations import matrix_to_quaternion, quaternion_continuity, quaternion_to_matrix
from .keyed import DistanceKeyed, Markers
from .profiles import SpeedProfile, Timeline, wrap_distance

Tensor = torch.Tensor

__all__ = ["Animation", "animate", "random_camera_paths"]

FRAMES = ("rmf", "frenet", "up", "none")
ORIENTATIONS = ("frame", "camera")


@dataclass
class Animation:
    """Frames of a batch of followers moving along a batch of curves.

    Orientations are unit quaternions ``(x, y, z, w)`` (scalar last), continuous from frame
    to frame. With ``orientation="frame"`` they rotate the world axes onto
    ``(tangent, normal, binormal)``; with ``"camera"`` onto a camera looking along the
    tangent with ``normal`` up (OpenGL/glTF: local ``-Z`` forward, ``+Y`` up). Planar
    curves turn about ``z`` (their ``normals`` are the left normals, no binormals).

    Attributes:
        tau: frame times ``(F,)`` in seconds.
        t: curve parameters ``(*batch, F)``.
        s: distances along the curve ``(*batch, F)`` in ``[0, L]``.
        s_unwrapped: distances counting laps (``"loop"`` playback and closed curves), for
            [`events`][torcharc.Animation.events].
        speed: signed ``ds/dτ`` of the profile ``(*batch, F)``.
        positions, tangents: ``(*batch, F, D)``.
        normals, binormals: ``(*batch, F, D)`` or ``None``.
        orientations: ``(*batch, F, 4)`` or ``None`` (curves in more than 3 dimensions).
        length: curve lengths ``L`` ``(*batch,)``.
        fps, mode, closed, frame, orientation: how the frames were made.
        markers: optional [`Markers`][torcharc.Markers] carried along (exported with the frames).
        metadata: free-form JSON-serialisable data (exported with the frames).
    """

    tau: Tensor
    t: Tensor
    s: Tensor
    s_unwrapped: Tensor
    speed: Tensor
    positions: Tensor
    tangents: Tensor
    normals: Tensor | None
    binormals: Tensor | None
    orientations: Tensor | None
    length: Tensor
    fps: float
    mode: str = "once"
    closed: bool = False
    frame: str = "rmf"
    orientation: str = "frame"
    markers: Markers | None = None
    metadata: dict = field(default_factory=dict)

    @property
    def batch_shape(self) -> torch.Size:
        return self.positions.shape[:-2]

    @property
    def num_frames(self) -> int:
        return self.positions.shape[-2]

    @property
    def dim(self) -> int:
        return self.positions.shape[-1]

    def rotation_matrices(self) -> Tensor | None:
        """Rotation matrices of `orientations`, ``(*batch, F, 3, 3)`` (or ``None``)."""
        return None if self.orientations is None else quaternion_to_matrix(self.orientations)

    def events(self) -> list[dict]:
        """Marker crossings between consecutive frames (see
        [`Markers.events`][torcharc.Markers.events])."""
        if self.markers is None:
            raise ValueError("this animation has no markers; pass markers= to animate()")
        return self.markers.events(self.s_unwrapped)

    def __getitem__(self, index) -> Animation:
        """The animation of some curves of the batch: ``anim[2]``, ``anim[1:3]``, ``anim[mask]``.

        The index addresses the batch dimensions only, as it would index
        [`length`][torcharc.Animation]; every per-curve field is indexed alike, while the
        frame times ``tau``, the settings and the metadata are shared. Batched markers are
        indexed with the curves.

        Raises:
            IndexError: an index with more dimensions than the batch, or out of range.

        Shape:
            - returns: batch shape ``length[index].shape``; ``F`` frames as before.
        """
        key = index if isinstance(index, tuple) else (index,)
        try:
            self.length[key]
        except IndexError as err:
            raise IndexError(f"index {index!r} does not fit an animation of batch shape "
                             f"{tuple(self.batch_shape)}: {err}") from None
        values = {name: None if getattr(self, name) is None
                  else getattr(self, name)[(*key, *(slice(None),) * trailing)]
                  for name, trailing in _PER_CURVE.items()}
        markers = self.markers
        if markers is not None:
            batch = self.batch_shape
            d, p = markers.distances, markers.period
            if d.ndim > 1:
                d = d.expand(*batch, d.shape[-1])[(*key, slice(None))]
            if p is not None and p.ndim > 0:
                p = p.expand(batch)[key]
            markers = Markers(d, markers.names, period=p)
        return replace(self, **values, markers=markers, metadata=dict(self.metadata))

    @classmethod
    def concat(cls, animations: Sequence[Animation], dim: int = 0) -> Animation:
        """Join animations of the same frames along a batch dimension, like ``torch.cat``.

        Every animation must have the same frame times ``tau``, settings (``fps``,
        ``mode``, ``closed``, ``frame``, ``orientation``), metadata, dtype, space dimension
        and optional fields, and batch shapes that differ only along ``dim``. Markers must
        be absent from all or have the same names in all; shared markers that are equal
        stay shared, others are joined per curve.

        Args:
            animations: one or more [`Animation`][torcharc.Animation] objects.
            dim: the batch dimension to join along (negative counts from the last batch
                dimension).

        Returns:
            the joined [`Animation`][torcharc.Animation].

        Raises:
            TypeError: an element that is not an Animation, a non-int ``dim``.
            ValueError: no animations, a ``dim`` outside the batch dimensions, animations
                that differ in anything but their curves.

        Shape:
            - returns: the batch shapes summed along ``dim``; ``F`` frames as before.
        """
        parts = list(animations)
        if not parts:
            raise ValueError("concat needs at least one animation")
        for i, a in enumerate(parts):
            if not isinstance(a, Animation):
                raise TypeError(f"animations[{i}] must be an Animation, got {type(a).__name__}")
        if isinstance(dim, bool) or not isinstance(dim, int):
            raise TypeError(f"dim must be an int, got {type(dim).__name__}")
        first = parts[0]
        nb = len(first.batch_shape)
        if not -nb <= dim < nb:
            raise ValueError(f"dim must be a batch dimension in [{-nb}, {nb}) for batch shape "
                             f"{tuple(first.batch_shape)}, got {dim}")
        dim %= nb
        for i, a in enumerate(parts[1:], start=1):
            for name in ("fps", "mode", "closed", "frame", "orientation", "metadata", "dim"):
                if getattr(a, name) != getattr(first, name):
                    raise ValueError(f"animations[{i}] has {name} {getattr(a, name)!r}, "
                                     f"animations[0] has {getattr(first, name)!r}")
            if a.positions.dtype != first.positions.dtype:
                raise ValueError(f"animations[{i}] has dtype {a.positions.dtype}, "
                                 f"animations[0] has {first.positions.dtype}")
            if a.tau.shape != first.tau.shape or not torch.equal(a.tau, first.tau):
                raise ValueError(f"animations[{i}] has other frame times tau than animations[0]")
            other, own = list(a.batch_shape), list(first.batch_shape)
            if len(other) != nb or other[:dim] + other[dim + 1:] != own[:dim] + own[dim + 1:]:
                raise ValueError(f"animations[{i}] has batch shape {tuple(other)}, which differs "
                                 f"from {tuple(own)} outside dim {dim}")
            missing = [n for n in _PER_CURVE
                       if (getattr(a, n) is None) != (getattr(first, n) is None)]
            if missing:
                raise ValueError(f"animations[{i}] and animations[0] differ in which of "
                                 f"{missing} they hold")
        values = {name: None if getattr(first, name) is None
                  else torch.cat([getattr(a, name) for a in parts], dim)
                  for name in _PER_CURVE}
        return replace(first, **values, markers=_concat_markers(parts, dim),
                       metadata=dict(first.metadata))


# Per-curve fields of an Animation and how many of their trailing dimensions are not batch
# dimensions (``tau`` is shared by every curve).
_PER_CURVE = {"t": 1, "s": 1, "s_unwrapped": 1, "speed": 1, "positions": 2, "tangents": 2,
              "normals": 2, "binormals": 2, "orientations": 2, "length": 0}


def _concat_markers(parts: list[Animation], dim: int) -> Markers | None:
    """The markers of animations joined along batch dimension ``dim``."""
    markers = [a.markers for a in parts]
    first = markers[0]
    if all(m is None for m in markers):
        return None
    if any(m is None or m.names != first.names or len(m) != len(first) for m in markers):
        raise ValueError("animations to concat must all have no markers or markers with the "
                         "same names")
    periods = [m.period for m in markers]
    if any((p is None) != (periods[0] is None) for p in periods):
        raise ValueError("animations to concat must all have marker periods or none")

    def same(m: Markers) -> bool:
        return (m.distances.ndim == 1 and torch.equal(m.distances, first.distances)
                and (m.period is None or (m.period.ndim == 0
                                          and torch.equal(m.period, first.period))))

    if all(same(m) for m in markers):
        return first
    distances = torch.cat([m.distances.expand(*a.batch_shape, len(m))
                           for m, a in zip(markers, parts, strict=True)], dim)
    period = None if periods[0] is None else torch.cat(
        [p.expand(a.batch_shape) for p, a in zip(periods, parts, strict=True)], dim)
    return Markers(distances, first.names, period=period)


def _planar_orientation(tangent: Tensor) -> Tensor:
    """Quaternions of the rotation about ``z`` by the heading ``atan2(T_y, T_x)``."""
    half = 0.5 * torch.atan2(tangent[..., 1], tangent[..., 0])
    zero = torch.zeros_like(half)
    return quaternion_continuity(torch.stack([zero, zero, torch.sin(half), torch.cos(half)], -1))


def animate(curve: Curve, profile: SpeedProfile, *, fps: float = 30.0,
            num_frames: int | None = None, tau=None, mode: str = "once", method="table",
            table: ArcLengthTable | None = None, frame: str = "rmf", up=None, roll=None,
            orientation: str = "frame", frame_samples: int = 32, markers: Markers | None = None,
            metadata: dict | None = None, **options) -> Animation:
    """Animate a batch of curves under a speed profile: ``τ -> s -> t -> P`` and frames.

    1. The curve length ``L`` is measured (from the table for ``"table"``/``"newton"``) and
       bound to the profile if it has none ([`SpeedProfile.bind`][torcharc.SpeedProfile.bind]); the
       profile is cast to the curve's dtype and device.
    2. Frame times ``τ_k = k/fps`` (``num_frames`` of them, default one playback cycle, see
       [`Timeline.frame_count`][torcharc.Timeline.frame_count]), or the given ``tau``; the loop
       ``mode`` maps them to profile time and distance ``s``; closed curves take ``s mod L``, open
       ones clamp.
    3. ``t = invert(curve, s, method=...)``, then positions, unit tangents and frames.

    Args:
        curve: any [`Curve`][torcharc.Curve] (frames need ``D = 3``; planar curves get
            headings).
        profile: a [`SpeedProfile`][torcharc.SpeedProfile] whose batch shape broadcasts to the
            curve's.
        fps: frames per second.
        num_frames: frame count (default: one cycle of the longest profile).
        tau: explicit frame times ``(F,)`` instead of ``fps``/``num_frames``.
        mode: ``"once"``, ``"loop"`` or ``"ping-pong"``.
        method: inversion method, ``"table"``, ``"newton"``, ``"ode"`` or a config object.
        table: a prebuilt [`ArcLengthTable`][torcharc.ArcLengthTable] of ``curve`` to reuse.
        frame: ``"rmf"`` (rotation-minimising, default), ``"frenet"`` (falls back to the RMF
            where the curvature vanishes), ``"up"`` (level, normal towards ``up``) or
            ``"none"``.
        up: up vector ``(3,)`` or ``(*batch, 3)``: the RMF's first normal, the ``"up"``
            frame's target (default ``z``).
        roll: turn about the tangent in radians: a number, ``(*batch, F)`` tensor, or a
            [`DistanceKeyed`][torcharc.DistanceKeyed] evaluated at ``s``.
        orientation: ``"frame"`` or ``"camera"`` quaternions (see
            [`Animation`][torcharc.Animation]).
        frame_samples: RMF reference steps per curve piece.
        markers: [`Markers`][torcharc.Markers] to carry along for
            [`Animation.events`][torcharc.Animation.events] and export.
        metadata: JSON-serialisable dict stored on the result.
        **options: options of the inversion method (e.g. ``max_iterations=8``, ``size=512``).

    Returns:
        [`Animation`][torcharc.Animation].

    Raises:
        TypeError: ``curve`` not a Curve, ``profile`` not a SpeedProfile, bad option kinds.
        ValueError: unknown ``mode``/``frame``/``orientation``/method, a profile batch that
            does not broadcast to the curve's, a ``tau`` that is not 1-D.

    Example:
        >>> curve = torcharc.CatmullRom(torch.randn(4, 5, 3))
        >>> anim = animate(curve, torcharc.Ease(duration=2.0), fps=10)
        >>> anim.positions.shape, anim.orientations.shape
        (torch.Size([4, 21, 3]), torch.Size([4, 21, 4]))
    """
    p = prepare(curve, method, M.INVERSION_METHODS, options, table)
    if not isinstance(profile, SpeedProfile):
        raise TypeError(f"profile must be a SpeedProfile (e.g. torcharc.ConstantSpeed), got "
                        f"{type(profile).__name__}")
    frame = check_choice("frame", frame, FRAMES)
    orientation = check_choice("orientation", orientation, ORIENTATIONS)
    with p.computing():
        anim = _animate(p.work, profile, p.config, fps=fps, num_frames=num_frames, tau=tau,
                        mode=mode, table=table, frame=frame, up=up, roll=roll,
                        orientation=orientation, frame_samples=frame_samples, markers=markers,
                        metadata=metadata)
    if not p.guarded:
        return anim
    return replace(anim, **{name: p.answer(getattr(anim, name)) for name in (
        "tau", "t", "s", "s_unwrapped", "speed", "positions", "tangents", "normals",
        "binormals", "orientations", "length")})


def _animate(curve: Curve, profile: SpeedProfile, config: M.Method, *, fps, num_frames, tau,
             mode, table, frame, up, roll, orientation, frame_samples, markers,
             metadata) -> Animation:
    """The body of `animate` on a prepared curve and config."""
    table = config.table_for(curve, table)
    length = config.total_length(curve, table)

    profile = profile.bind(length)          # in the curve's dtype and device; never in place
    batch = tuple(curve.batch_shape)
    try:
        joint = broadcast_shapes(tuple(profile.batch_shape), batch)
    except RuntimeError:
        joint = None
    if joint != torch.Size(batch):
        raise ValueError(f"the profile's batch shape {tuple(profile.batch_shape)} must "
                         f"broadcast to the curve's {batch}")
    timeline = Timeline(profile, mode=mode, fps=fps)
    if tau is None:
        tau = timeline.frame_times(num_frames)
    else:
        tau = as_float_tensor("tau", tau, dtype=curve.dtype,
                              device=None if isinstance(tau, Tensor) else curve.device)
        if tau.ndim != 1:
            raise ValueError(f"tau must have shape (F,), got {tuple(tau.shape)}")
    closed = curve.closed
    s_unwrapped = timeline.unwrapped_distance(tau).expand(*batch, tau.shape[-1])
    s_local = timeline.distance(tau).expand(*batch, tau.shape[-1])
    s = wrap_distance(s_unwrapped if closed else s_local, length, closed)
    t = inverse(curve, s, config, table=table)
    positions, velocity = curve.derivatives(t, 1)
    tangents = velocity / safe_norm(velocity).clamp(min=torch.finfo(curve.dtype).tiny)[..., None]
    roll_values = roll(s) if isinstance(roll, DistanceKeyed) else roll

    normals = binormals = orientations = None
    if curve.dim == 3 and frame != "none":
        if frame == "up":
            fr = up_frame(curve, t, (0.0, 0.0, 1.0) if up is None else up, roll=roll_values)
        else:
            fr = rotation_minimizing_frame(curve, t, up=up, roll=roll_values,
                                           samples=frame_samples)
            if frame == "frenet":
                fren = frenet_frame(curve, t)
                ok = fren.defined[..., None]
                rolled = fren.frame().rolled(roll_values)
                fr = Frame(fr.tangent, torch.where(ok, rolled.normal, fr.normal),
                           torch.where(ok, rolled.binormal, fr.binormal))
        normals, binormals = fr.normal, fr.binormal
        matrix = fr.matrix() if orientation == "frame" else fr.camera_matrix()
        orientations = quaternion_continuity(matrix_to_quaternion(matrix))
    elif curve.dim == 2 and frame != "none":
        normals = torch.stack([-tangents[..., 1], tangents[..., 0]], dim=-1)
        orientations = _planar_orientation(tangents)

    return Animation(
        tau=tau, t=t, s=s, s_unwrapped=s_unwrapped,
        speed=timeline.speed(tau).expand(*batch, tau.shape[-1]),
        positions=positions, tangents=tangents, normals=normals, binormals=binormals,
        orientations=orientations, length=length.expand(batch), fps=float(fps), mode=mode,
        closed=closed, frame=frame, orientation=orientation, markers=markers,
        metadata=dict(metadata or {}),
    )


def random_camera_paths(num_paths: int, num_waypoints: int = 6, *, dim: int = 3,
                        extent: float = 10.0, step: float | None = None, turn: float = 0.5,
                        closed: bool = False, alpha: float = 0.5,
                        generator: torch.Generator | None = None,
                        dtype: torch.dtype | None = None,
                        device: torch.device | str | None = None) -> CatmullRom:
    """Random smooth paths through random waypoints, for data-set creation.

    Each path starts uniformly in the cube ``[-extent/2, extent/2]^D`` and walks
    ``num_waypoints - 1`` steps of length ``step·U(0.5, 1.5)`` whose directions drift
    smoothly (``d_k ∝ d_0 + turn·Σ_{j<=k} n_j`` with Gaussian ``n_j``, so small ``turn``
    gives gentle bends); the waypoints are joined by a centripetal Catmull-Rom spline (no
    cusps or self-intersections within a segment). Reproducible with ``generator``.

    Args:
        num_paths: batch size ``B``.
        num_waypoints: waypoints per path, ``>= 2`` (``>= 3`` when closed).
        dim: space dimension ``D``.
        extent: size of the start cube.
        step: mean step length (default ``extent / 2``).
        turn: direction drift per step.
        closed: join the last waypoint back to the first.
        alpha: Catmull-Rom knot exponent (0.5 centripetal).
        generator, dtype, device: for the random draws.

    Returns:
        a [`CatmullRom`][torcharc.CatmullRom] with batch shape ``(B,)``.

    Raises:
        TypeError: non-int counts.
        ValueError: counts below their minimum, non-positive ``extent``/``step``.
    """
    num_paths = check_positive_int("num_paths", num_paths)
    num_waypoints = check_positive_int("num_waypoints", num_waypoints,
                                       minimum=3 if closed else 2)
    dim = check_positive_int("dim", dim)
    step = extent / 2.0 if step is None else step
    for name, value in (("extent", extent), ("step", step), ("turn", turn)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    if extent <= 0 or step <= 0:
        raise ValueError(f"extent and step must be > 0, got extent={extent}, step={step}")
    dtype = dtype or torch.get_default_dtype()
    kw = {"generator": generator, "dtype": dtype, "device": device}
    start = (torch.rand(num_paths, 1, dim, **kw) - 0.5) * extent
    first = torch.randn(num_paths, 1, dim, **kw)
    first = first / safe_norm(first)[..., None].clamp(min=1e-12)
    drift = turn * torch.randn(num_paths, num_waypoints - 1, dim, **kw).cumsum(-2)
    directions = first + drift
    directions = directions / safe_norm(directions)[..., None].clamp(min=1e-12)
    lengths = step * (0.5 + torch.rand(num_paths, num_waypoints - 1, 1, **kw))
    waypoints = torch.cat([start, start + (directions * lengths).cumsum(-2)], dim=-2)
    return CatmullRom(waypoints, alpha=alpha, closed=closed)
