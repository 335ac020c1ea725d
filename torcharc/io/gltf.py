"""glTF 2.0 out: an [`Animation`][torcharc.Animation] as keyframed nodes in a ``.glb`` file,
or a ``.gltf`` JSON file with its buffer beside it or embedded.

Written with pygltflib (extra ``torch-arclength[gltf]``) to the rules the Khronos glTF validator
checks: float32 data, 4-byte aligned buffer views (vertex data with its ``ARRAY_BUFFER``
target, animation data without one), ``min``/``max`` on every accessor, keyframe times
``>= 0`` and strictly increasing, unit quaternions.
"""

from __future__ import annotations

import base64
import math
import os
from pathlib import Path

import numpy as np
import torch

__all__ = ["save_gltf"]

_ARRAY_BUFFER = 34962
_FLOAT = 5126
_LINE_STRIP = 3
_TYPES = {1: "SCALAR", 3: "VEC3", 4: "VEC4"}


def _pygltflib():
    try:
        import pygltflib
    except ImportError as err:              # pragma: no cover - depends on the environment
        raise ImportError("writing glTF needs pygltflib: "
                          "pip install 'torch-arclength[gltf]'") from err
    return pygltflib


def save_gltf(animation, path: str | os.PathLike, *, path_mesh: bool = True,
              embed: bool = False, yfov: float = math.radians(50.0)) -> Path:
    """Write an animation as a glTF 2.0 file that engines and Blender load: binary
    (``.glb``) or JSON (``.gltf``), chosen by the extension.

    Each curve of the batch becomes a node ``"curve {i}"`` (the batch flattened in row-major
    order) whose ``translation`` follows the animation's positions and, when it has
    orientations, whose ``rotation`` follows its quaternions ``(x, y, z, w)``: one glTF
    animation, ``LINEAR`` keyframes at the frame times ``tau``. A planar (2-D) animation
    lies in the ``z = 0`` plane (its headings already turn about ``z``). The follower
    nodes rest at their first frame. With ``path_mesh`` each curve's path, its positions in
    frame order, is also a ``LINE_STRIP`` mesh on its own static node ``"path {i}"``.
    The node's ``extras`` hold the curve's length; the animation's hold ``fps``, ``mode``
    and the batch shape. An animation made with ``orientation="camera"`` (its quaternions
    turn a glTF camera, local ``-Z`` forward and ``+Y`` up, to look along the path) also
    gets a perspective camera ``"camera {i}"`` on each follower node, so a viewer can look
    through it.

    A ``.gltf`` file is JSON; its buffer is a file beside it (the same name ending in
    ``.bin``, referenced by that relative name), or with ``embed`` a base64 data URI in the
    JSON itself (one self-contained file).

    Args:
        animation: an [`Animation`][torcharc.Animation] of ``D = 2`` or ``3``.
        path: the file to write, ending in ``.glb`` or ``.gltf``.
        path_mesh: add the paths as line meshes.
        embed: for ``.gltf``, hold the buffer in the JSON as a data URI instead of a
            ``.bin`` file (not for ``.glb``, whose buffer is always inside).
        yfov: vertical field of view of the cameras, radians in ``(0, π)``.

    Returns:
        the path written (the ``.gltf`` or ``.glb`` file).

    Raises:
        ImportError: pygltflib is not installed (``pip install 'torch-arclength[gltf]'``).
        TypeError: ``animation`` not an Animation, ``path_mesh`` or ``embed`` not a bool,
            ``yfov`` not a number.
        ValueError: a dimension other than 2 or 3, no frames, frame times that are negative
            or not strictly increasing in float32, non-finite positions or orientations, a
            zero quaternion, a file name not ending in ``.glb`` or ``.gltf``, ``embed`` with
            ``.glb``, ``yfov`` outside ``(0, π)``.

    Shape:
        - ``animation.positions``: ``(*batch, F, D)``; ``animation.orientations``:
          ``(*batch, F, 4)`` or ``None``; ``animation.tau``: ``(F,)``.
    """
    from ..motion.animation import Animation

    if not isinstance(animation, Animation):
        raise TypeError(f"animation must be a torcharc Animation, got {type(animation).__name__}")
    for name, flag in (("path_mesh", path_mesh), ("embed", embed)):
        if not isinstance(flag, bool):
            raise TypeError(f"{name} must be a bool, got {type(flag).__name__}")
    if isinstance(yfov, bool) or not isinstance(yfov, (int, float)):
        raise TypeError(f"yfov must be a number (radians), got {type(yfov).__name__}")
    if not 0.0 < yfov < math.pi:
        raise ValueError(f"yfov must be in (0, π) radians, got {yfov}")
    path = Path(path)
    binary = path.suffix.lower() == ".glb"
    if not binary and path.suffix.lower() != ".gltf":
        raise ValueError(f"path must name a glTF file ending in .glb (binary) or .gltf (JSON), "
                         f"got {str(path)!r}")
    if embed and binary:
        raise ValueError("embed applies to .gltf files only; a .glb holds its buffer inside")
    g = _pygltflib()

    batch = tuple(animation.batch_shape)
    positions = _numpy(animation.positions).reshape(-1, *animation.positions.shape[-2:])
    B, F, D = positions.shape
    if D not in (2, 3):
        raise ValueError(f"glTF export needs a 2-D or 3-D animation, got positions of shape "
                         f"{tuple(animation.positions.shape)} (D = {D})")
    if F < 1:
        raise ValueError("the animation has no frames (F = 0)")
    times = _numpy(animation.tau).astype(np.float32)
    _check_times(times, F)
    if D == 2:
        positions = np.concatenate([positions, np.zeros((B, F, 1))], axis=-1)
    translations = positions.astype(np.float32)
    if not np.isfinite(translations).all():
        raise ValueError("animation.positions must be finite to be exported")
    rotations = None
    if animation.orientations is not None:
        rotations = _unit_quaternions(_numpy(animation.orientations).reshape(B, F, 4))
    lengths = np.broadcast_to(_numpy(animation.length), batch).reshape(-1)

    writer = _Writer()
    time_accessor = writer.accessor(times[:, None], animation=True)
    nodes, meshes, samplers, channels, cameras = [], [], [], [], []
    with_cameras = animation.orientation == "camera" and rotations is not None
    extent = float(np.ptp(translations.reshape(-1, 3), axis=0).max()) if F else 0.0
    for b in range(B):
        node = len(nodes)
        if with_cameras:
            cameras.append(g.Camera(name=f"camera {b}", type="perspective",
                                    perspective=g.Perspective(
                                        yfov=float(yfov), znear=max(1e-3 * extent, 1e-6))))
        nodes.append(g.Node(name=f"curve {b}", translation=translations[b, 0].tolist(),
                            rotation=None if rotations is None else rotations[b, 0].tolist(),
                            camera=b if with_cameras else None,
                            extras={"length": float(lengths[b])}))
        outputs = [("translation", translations[b])]
        if rotations is not None:
            outputs.append(("rotation", rotations[b]))
        for target, values in outputs:
            samplers.append(g.AnimationSampler(input=time_accessor, interpolation="LINEAR",
                                               output=writer.accessor(values, animation=True)))
            channels.append(g.AnimationChannel(
                sampler=len(samplers) - 1,
                target=g.AnimationChannelTarget(node=node, path=target)))
        if path_mesh and F >= 2:
            vertices = writer.accessor(translations[b], animation=False)
            meshes.append(g.Mesh(name=f"path {b}", primitives=[
                g.Primitive(attributes=g.Attributes(POSITION=vertices), mode=_LINE_STRIP)]))
            nodes.append(g.Node(name=f"path {b}", mesh=len(meshes) - 1))

    blob = writer.blob()
    gltf = g.GLTF2(
        asset=g.Asset(version="2.0", generator="torcharc"),
        scene=0,
        scenes=[g.Scene(name="torcharc", nodes=list(range(len(nodes))))],
        nodes=nodes,
        meshes=meshes,
        accessors=writer.accessors,
        bufferViews=writer.views,
        cameras=cameras,
        buffers=[g.Buffer(byteLength=len(blob))],
        animations=[g.Animation(name="torcharc", samplers=samplers, channels=channels,
                                extras={"fps": float(animation.fps), "mode": animation.mode,
                                        "closed": bool(animation.closed),
                                        "batch_shape": list(batch)})],
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    if binary:
        gltf.set_binary_blob(blob)
        gltf.save_binary(str(path))
    elif embed:
        gltf.buffers[0].uri = ("data:application/octet-stream;base64,"
                               + base64.b64encode(blob).decode("ascii"))
        gltf.save_json(str(path))
    else:
        buffer = path.with_suffix(".bin")
        buffer.write_bytes(blob)
        gltf.buffers[0].uri = buffer.name
        gltf.save_json(str(path))
    return path


class _Writer:
    """Accumulates float32 accessors, one 4-byte aligned buffer view each."""

    def __init__(self) -> None:
        self.g = _pygltflib()
        self.chunks: list[bytes] = []
        self.offset = 0
        self.views: list = []
        self.accessors: list = []

    def accessor(self, values: np.ndarray, *, animation: bool) -> int:
        values = np.ascontiguousarray(values, dtype="<f4")
        count, width = values.shape
        data = values.tobytes()
        self.views.append(self.g.BufferView(
            buffer=0, byteOffset=self.offset, byteLength=len(data),
            target=None if animation else _ARRAY_BUFFER))
        self.chunks.append(data)
        self.offset += len(data)                 # float32 data: always a multiple of 4
        self.accessors.append(self.g.Accessor(
            bufferView=len(self.views) - 1, byteOffset=0, componentType=_FLOAT, count=count,
            type=_TYPES[width], min=values.min(axis=0).tolist(),
            max=values.max(axis=0).tolist()))
        return len(self.accessors) - 1

    def blob(self) -> bytes:
        return b"".join(self.chunks)


def _numpy(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().to("cpu", torch.float64).numpy()
    return np.asarray(x, dtype=np.float64)


def _check_times(times: np.ndarray, frames: int) -> None:
    if times.shape != (frames,):
        raise ValueError(f"animation.tau must have shape (F,) = ({frames},), got "
                         f"{tuple(times.shape)}")
    if not np.isfinite(times).all():
        raise ValueError("animation.tau must be finite")
    if times[0] < 0:
        raise ValueError(f"glTF keyframe times must be >= 0, got tau[0] = {float(times[0])}")
    steps = np.diff(times)
    if steps.size and not (steps > 0).all():
        i = int(np.argmin(steps > 0))
        raise ValueError(
            f"glTF keyframe times must be strictly increasing in float32, but tau[{i}] = "
            f"{float(times[i])} and tau[{i + 1}] = {float(times[i + 1])}")


def _unit_quaternions(q: np.ndarray) -> np.ndarray:
    if not np.isfinite(q).all():
        raise ValueError("animation.orientations must be finite to be exported")
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if (norm <= 0).any():
        raise ValueError("animation.orientations holds a zero quaternion, which is no rotation")
    unit = (q / norm).astype(np.float32)
    # Rounding to float32 leaves |q| within a few ulps of 1; one more division in float32
    # keeps it there whatever the input's scale was.
    return (unit / np.linalg.norm(unit, axis=-1, keepdims=True)).astype(np.float32)

