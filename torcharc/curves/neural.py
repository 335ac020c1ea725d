"""Learnable neural curves: a batch of small independent MLPs ``t -> R^D``."""

from __future__ import annotations

import math

import torch
from torch import nn

from .._validation import check_positive_int
from .base import Curve
from .function import check_batch_shape, forward_mode_derivatives

Tensor = torch.Tensor

_OUTPUT_SCALE = 0.1


class MLPCurve(Curve):
    """A batch of independent learnable MLP curves, ``P(t) = p0 + t·v + g(t)``.

    ``g`` is a multilayer perceptron with ``tanh`` activations (smooth, so velocities and
    accelerations are meaningful) applied to the features of ``t``: ``2t - 1`` and, with
    ``fourier_features = F > 0``, ``sin(πkt), cos(πkt)`` for ``k = 1..F``. Every curve of the
    batch has its own weights, shaped ``(*batch, in, out)`` and applied with batched matrix
    products, so the whole batch is evaluated at once. Derivatives are exact, by
    forward-mode autodiff (`forward_mode_derivatives`), and
    gradients reach every parameter through positions and derivatives alike.

    **Initialisation.** ``p0 = 0`` and ``v = e_1`` (the unit vector of the first axis); the
    hidden layers use ``nn.Linear``'s default ``U(±1/√fan_in)``, and the output layer the same
    scaled by ``0.1`` with zero bias. Each curve therefore starts as the unit segment from the
    origin along the first axis plus a small smooth random bend (``|g| ≲ 0.1``), with speed
    close to 1 and no cusp — a good starting point for fitting. Use `torch.manual_seed`
    for reproducible initial curves.

    Args:
        dim: dimension ``D`` of the space (``>= 1``).
        hidden: width of the hidden layers.
        layers: number of linear layers (``>= 1``; ``layers - 1`` hidden layers; ``1`` makes
            ``g`` affine in the features).
        batch_shape: batch shape of independent curves.
        fourier_features: number ``F >= 0`` of sine/cosine frequency pairs in the input.
        dtype: floating dtype of the parameters (default: the default dtype).
        device: device of the parameters (default: CPU).

    Raises:
        TypeError: non-int sizes, a non-floating ``dtype``.
        ValueError: ``dim``, ``hidden`` or ``layers`` < 1, ``fourier_features`` < 0, negative
            batch sizes.

    Shape:
        - parameters: ``weight_l`` ``(*batch, in_l, out_l)``, ``bias_l`` ``(*batch, out_l)``,
          ``origin`` and ``direction`` ``(*batch, D)``.
        - ``t``: ``(N,)`` or ``(*batch, N)``; returns ``(*batch, N, D)``.

    Example:
        >>> curve = MLPCurve(2, batch_shape=(4,), fourier_features=2)
        >>> curve(torch.linspace(0, 1, 10)).shape
        torch.Size([4, 10, 2])
    """

    def __init__(self, dim: int, *, hidden: int = 64, layers: int = 3, batch_shape=(),
                 fourier_features: int = 0, dtype: torch.dtype | None = None,
                 device: torch.device | str | None = None) -> None:
        super().__init__()
        dim = check_positive_int("dim", dim)
        hidden = check_positive_int("hidden", hidden)
        layers = check_positive_int("layers", layers)
        self._fourier = check_positive_int("fourier_features", fourier_features, minimum=0)
        batch = check_batch_shape(batch_shape)
        dtype = torch.get_default_dtype() if dtype is None else dtype
        if not isinstance(dtype, torch.dtype) or not dtype.is_floating_point:
            raise TypeError(f"dtype must be a floating torch.dtype, got {dtype!r}")
        factory = {"dtype": dtype, "device": device}
        widths = [1 + 2 * self._fourier] + [hidden] * (layers - 1) + [dim]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for i, (fan_in, fan_out) in enumerate(zip(widths[:-1], widths[1:], strict=True)):
            bound = 1.0 / math.sqrt(fan_in)
            last = i == layers - 1
            scale = _OUTPUT_SCALE if last else 1.0
            w = torch.empty(*batch, fan_in, fan_out, **factory).uniform_(-bound, bound) * scale
            b = (torch.zeros(*batch, fan_out, **factory) if last
                 else torch.empty(*batch, fan_out, **factory).uniform_(-bound, bound))
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(b))
        self.origin = nn.Parameter(torch.zeros(*batch, dim, **factory))
        direction = torch.zeros(*batch, dim, **factory)
        direction[..., 0] = 1.0
        self.direction = nn.Parameter(direction)

    @property
    def batch_shape(self) -> torch.Size:
        return self.origin.shape[:-1]

    @property
    def dim(self) -> int:
        return self.origin.shape[-1]

    @property
    def dtype(self) -> torch.dtype:
        return self.origin.dtype

    @property
    def device(self) -> torch.device:
        return self.origin.device

    @property
    def fourier_features(self) -> int:
        return self._fourier

    def extra_repr(self) -> str:
        widths = [self.weights[0].shape[-2]] + [w.shape[-1] for w in self.weights]
        return (f"batch_shape={tuple(self.batch_shape)}, dim={self.dim}, widths={widths}, "
                f"fourier_features={self._fourier}")

    def _features(self, t: Tensor) -> Tensor:
        x = (2.0 * t - 1.0)[..., None]                                 # (..., N, 1)
        if not self._fourier:
            return x
        k = torch.arange(1, self._fourier + 1, dtype=t.dtype, device=t.device)
        angle = math.pi * t[..., None] * k                             # (..., N, F)
        return torch.cat([x, torch.sin(angle), torch.cos(angle)], dim=-1)

    def _evaluate(self, t: Tensor) -> Tensor:
        h = self._features(t)                                          # (..., N, in)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.matmul(h, w) + b[..., None, :]                    # (*batch, N, out)
            if i < last:
                h = torch.tanh(h)
        return h + self.origin[..., None, :] + t[..., None] * self.direction[..., None, :]

    def _derivatives(self, t: Tensor, order: int) -> list[Tensor]:
        return forward_mode_derivatives(self._evaluate, t, order)
