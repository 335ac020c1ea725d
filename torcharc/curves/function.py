"""Curves given by a user function ``t -> P(t)``, differentiated by forward-mode autodiff."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

from .._validation import broadcast_shapes, check_positive_int
from .base import Curve

Tensor = torch.Tensor


def forward_mode_derivatives(fn: Callable[[Tensor], Tensor], t: Tensor,
                             order: int) -> list[Tensor]:
    """``[P(t), P'(t), ..., P^(order)(t)]`` of an elementwise map by nested forward-mode AD.

    Each level is one `torch.func.jvp` with tangent ``ones_like(t)``: since ``P(t_i)``
    depends on ``t_i`` only, the Jacobian-vector product is the derivative at every sample at
    once. Level ``k`` differentiates the tuple of level ``k - 1``, so ``order`` levels give all
    derivatives in one nested pass. Tensors that ``fn`` closes over (parameters included)
    keep their ordinary autograd history, so ``backward`` reaches them through every
    returned derivative.

    Shape:
        - ``t``: any shape ``S``; ``fn(t)``: ``(*S', D)`` elementwise in ``t``.
        - returns: ``order + 1`` tensors shaped like ``fn(t)``.
    """

    def level(k: int) -> Callable[[Tensor], tuple[Tensor, ...]]:
        if k == 0:
            return lambda x: (fn(x),)
        inner = level(k - 1)

        def differentiated(x: Tensor) -> tuple[Tensor, ...]:
            primal, tangent = torch.func.jvp(inner, (x,), (torch.ones_like(x),))
            return (*primal, tangent[-1])

        return differentiated

    return list(level(order)(t))


def check_batch_shape(value) -> torch.Size:
    """``batch_shape=`` as a ``torch.Size`` of non-negative sizes, else TypeError/ValueError."""
    try:
        shape = torch.Size(value)
    except (TypeError, ValueError) as err:
        raise TypeError(f"batch_shape must be a tuple of ints, got {value!r}") from err
    if any(s < 0 for s in shape):
        raise ValueError(f"batch_shape must hold non-negative sizes, got {tuple(shape)}")
    return shape


def _module_tensor(module) -> Tensor | None:
    if isinstance(module, nn.Module):
        return next((x for x in [*module.parameters(), *module.buffers()]
                     if x.dtype.is_floating_point), None)
    return None


class FunctionCurve(Curve):
    """A curve given by a function ``fn: t -> P(t)``; derivatives by forward-mode autodiff.

    ``fn`` receives ``t`` of shape ``(N,)`` (shared by the batch) or ``(*batch, N)`` and must
    return ``(*batch, N, D)``, each point depending only on its own ``t`` (elementwise).
    Velocity, acceleration and higher derivatives are exact (to rounding), computed by nested
    `torch.func.jvp` on the whole batch at once. ``fn`` may close over tensors and
    ``nn.Parameter`` s: gradients reach them through positions and derivatives alike. If
    ``fn`` is an ``nn.Module`` it is registered as the submodule ``fn``, so its parameters
    are the curve's (``.to()``, optimisers and ``state_dict`` see them); tensors a plain
    function closes over are not moved or cast by ``.to()``.

    ``fn`` is called once at construction on a probe ``t = linspace(0, 1, 3)`` to infer
    `dim`, `dtype` and `device` (when not given) and to check its output shape. ``fn``
    must be written with torch operations (no NumPy, no ``.item()``) so that it can be
    differentiated.

    Args:
        fn: callable ``t -> P(t)`` as above.
        dim: expected ``D``; inferred from the probe if ``None``.
        batch_shape: batch shape of the curves ``fn`` describes; ``fn``'s output for a shared
            ``t`` must have a batch shape that broadcasts to it (outputs are expanded).
        dtype: dtype of the curve (of ``t`` fed to ``fn`` and of its output, which must
            match). Default: the dtype ``fn`` returns for a probe ``t`` of its module
            parameters' dtype, else of the default dtype.
        device: device of the curve; default: the device of ``fn``'s output for a probe
            ``t`` on its module parameters' device, else on the CPU.

    Raises:
        TypeError: ``fn`` not callable, or not returning a floating tensor.
        ValueError: ``fn``'s output is not ``(*batch, N, D)``, disagrees with ``dim`` or
            ``batch_shape``, or has another dtype or device than one given; ``fn`` fails
            on the probe.

    Shape:
        - ``t``: ``(N,)`` or ``(*batch, N)``; returns ``(*batch, N, D)``.

    Example:
        >>> spiral = FunctionCurve(lambda t: torch.stack([t * torch.cos(6 * t),
        ...                                               t * torch.sin(6 * t)], dim=-1))
        >>> spiral.velocity(torch.tensor([0.0]))
        tensor([[1., 0.]])
    """

    def __init__(self, fn: Callable[[Tensor], Tensor], dim: int | None = None, *,
                 batch_shape=(), dtype: torch.dtype | None = None,
                 device: torch.device | str | None = None) -> None:
        super().__init__()
        if not callable(fn):
            raise TypeError(f"fn must be callable t -> P(t), got {type(fn).__name__}")
        if isinstance(fn, nn.Module):
            self.fn = fn
        else:
            self._fn = fn
        self._batch = check_batch_shape(batch_shape)
        if dim is not None:
            dim = check_positive_int("dim", dim)
        ref = _module_tensor(fn)
        strict_dtype = dtype is not None
        if dtype is None:
            dtype = ref.dtype if ref is not None else torch.get_default_dtype()
        strict_device = device is not None
        if device is None:
            device = ref.device if ref is not None else torch.device("cpu")
        device = torch.device(device)
        probe_t = torch.linspace(0.0, 1.0, 3, dtype=dtype, device=device)
        try:
            with torch.no_grad():
                out = self._call(probe_t)
        except Exception as err:
            raise ValueError(
                f"fn failed on a probe t of shape (3,), dtype {dtype}, device {device}: {err}; "
                f"pass dtype=/device= matching the tensors fn uses"
            ) from err
        self._dim = self._check_output(out, probe_t, dim, strict_dtype)
        if strict_device and out.device != device:
            raise ValueError(f"fn returned a tensor on {out.device} for t on {device}; pass "
                             f"device={str(out.device)!r} or make fn return {device}")
        self.register_buffer("_like", torch.empty(0, dtype=out.dtype, device=out.device),
                             persistent=False)

    def _call(self, t: Tensor) -> Tensor:
        return self.fn(t) if "fn" in self._modules else self._fn(t)

    def _check_output(self, out, t: Tensor, dim: int | None, strict_dtype: bool) -> int:
        n = t.shape[-1]
        if not isinstance(out, Tensor) or not out.dtype.is_floating_point:
            what = f"dtype {out.dtype}" if isinstance(out, Tensor) else type(out).__name__
            raise TypeError(f"fn must return a floating-point tensor (*batch, N, D), got {what}")
        if out.ndim < 2 or out.shape[-2] != n:
            raise ValueError(
                f"fn must return shape (*batch, N, D) for t of shape (N,); for a probe t of "
                f"shape {tuple(t.shape)} it returned shape {tuple(out.shape)} (expected "
                f"(*batch, {n}, D); stack the coordinates on the last dimension)"
            )
        if dim is not None and out.shape[-1] != dim:
            raise ValueError(f"fn returns points of dimension D = {out.shape[-1]}, but dim = "
                             f"{dim} was given")
        try:
            ok = broadcast_shapes(out.shape[:-2], self._batch) == self._batch
        except RuntimeError:
            ok = False
        if not ok:
            raise ValueError(
                f"fn returned batch shape {tuple(out.shape[:-2])} for a shared t, which does "
                f"not broadcast to batch_shape={tuple(self._batch)}; pass "
                f"batch_shape={tuple(out.shape[:-2])}"
            )
        if strict_dtype and out.dtype != t.dtype:
            raise ValueError(
                f"fn returned dtype {out.dtype} for t of dtype {t.dtype}; pass "
                f"dtype={out.dtype} or make fn return {t.dtype}"
            )
        return out.shape[-1]

    @property
    def batch_shape(self) -> torch.Size:
        return self._batch

    @property
    def dim(self) -> int:
        return self._dim

    @property
    def dtype(self) -> torch.dtype:
        return self._like.dtype

    @property
    def device(self) -> torch.device:
        return self._like.device

    def _derivatives(self, t: Tensor, order: int) -> list[Tensor]:
        out = forward_mode_derivatives(self._call, t, order)
        shape = (*broadcast_shapes(self._batch, t.shape[:-1]), t.shape[-1], self._dim)
        return [d.expand(shape) for d in out]
