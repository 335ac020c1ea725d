"""Speed profiles and timelines: animation time ``τ`` to distance ``s`` along a path.

A [`SpeedProfile`][torcharc.SpeedProfile] is a batched, differentiable map ``τ -> s(τ)`` on
``[0, T]`` with its derivative ``ds/dτ`` (the speed), and an ``nn.Module`` whose parameters
are buffers. Every curve of a batch may have its own parameters: pass them as tensors of
shape ``(*batch,)`` (or ``(*batch, K)`` for keyed profiles). A
[`Timeline`][torcharc.Timeline] adds the playback clock: frames at an ``fps`` and a loop mode
(``"once"``, ``"loop"``, ``"ping-pong"``). Distances then go through any inversion method
(``s -> t``) and the curve (``t -> P``); [`torcharc.animate`][torcharc.animate] does all of that in
one call.

Profiles that need to know how far to go ([`ConstantSpeed`][torcharc.ConstantSpeed],
[`FixedDuration`][torcharc.FixedDuration], [`Ease`][torcharc.Ease],
[`Trapezoid`][torcharc.Trapezoid]) take ``length``; left as ``None`` it is filled with the curve
length by [`SpeedProfile.bind`][torcharc.SpeedProfile.bind] (which
[`torcharc.animate`][torcharc.animate] calls).

Modules: ``base`` (the abstract profiles), ``constant``, ``easing``, ``trapezoid``,
``piecewise`` (keyed by time), ``function`` (a user speed function) and ``timeline``.
"""

from .base import SpeedProfile
from .constant import ConstantSpeed, FixedDuration
from .easing import EASE_ENDS, EASINGS, Ease
from .function import SpeedFunction
from .piecewise import Checkpoints, PiecewiseLinearSpeed
from .timeline import LOOP_MODES, Timeline, wrap_distance
from .trapezoid import Trapezoid

__all__ = [
    "EASE_ENDS",
    "EASINGS",
    "LOOP_MODES",
    "Checkpoints",
    "ConstantSpeed",
    "Ease",
    "FixedDuration",
    "PiecewiseLinearSpeed",
    "SpeedFunction",
    "SpeedProfile",
    "Timeline",
    "Trapezoid",
    "wrap_distance",
]
