"""Small numerical kernels shared by the curve families and the arc-length code."""

from __future__ import annotations

import functools
import math

import torch

from ._validation import broadcast_shapes

Tensor = torch.Tensor


def cached(maxsize: int):
    """``functools.lru_cache(maxsize)`` for the small constant tables the library makes once
    (basis and quadrature maps, calibration ladders), traced through by ``torch.compile``.

    Dynamo ignores an ``lru_cache`` wrapper and traces the function itself, warning at every
    call site (five ``UserWarning``s on a compiled training step); while compiling, the
    function is called directly, so a compiled call traces what it did before, silently."""

    def wrap(fn):
        memo = functools.lru_cache(maxsize=maxsize)(fn)

        @functools.wraps(fn)
        def call(*args, **kwargs):
            if torch.compiler.is_compiling():
                return fn(*args, **kwargs)
            return memo(*args, **kwargs)

        call.cache_clear = memo.cache_clear
        return call

    return wrap


#: Target size of the intermediates of one block of a large evaluation (see `blocks`).
BLOCK_BYTES = 8 << 20


def blocks(count: int, rows: int, bytes_per_item: int) -> int:
    """Items per block when ``count`` items, each ``bytes_per_item`` in every one of ``rows``
    curves, are evaluated in blocks along the item axis.

    Why: a pass over a temporary of hundreds of MB runs at page-fault speed (the allocator
    maps fresh memory for every large tensor) and out of cache; blocks of a few MB are
    reused from the heap and stay in cache, two times faster end to end. Small problems are
    one block. Blocks hold at least 64 items, so the loop runs over blocks of many points,
    never over single samples.
    """
    per = max(64, BLOCK_BYTES // max(1, rows * bytes_per_item))
    return count if per >= count else per


def rows_at(x: Tensor, index: Tensor) -> Tensor:
    """Rows ``index`` ``(R,)`` of ``x`` ``(M, n)``: ``(R, n)``, gathered as single numbers.

    The same values as ``x.index_select(0, index)``, but the gradient is one
    ``scatter_add``: ``index_select``'s is an ``index_add``, which on the CPU adds row by
    row (one kernel call per row: 7 ms for 90,000 rows of 8)."""
    n = x.shape[-1]
    at = (index * n).unsqueeze(-1) + torch.arange(n, device=index.device)
    return x.reshape(-1).gather(0, at.reshape(-1)).view(-1, n)


def _norm_forward(v: Tensor, dim: int) -> Tensor:
    size = v.shape[dim]
    if 1 <= size <= 4:
        # Curves live in 2-4 dimensions: one fused multiply-add per coordinate over long rows
        # is 1.5-3 times faster than a reduction over a tiny axis.
        first = v.select(dim, 0)
        sq = first * first
        for d in range(1, size):
            x = v.select(dim, d)
            sq = torch.addcmul(sq, x, x)
    else:
        sq = (v * v).sum(dim)
    # (Called without autograd: the square root's infinite slope at 0 is `_SafeNorm`'s.)
    return torch.sqrt(sq)


class _SafeNorm(torch.autograd.Function):
    """The norm with gradient ``v/|v|`` where ``|v| > 0`` and 0 where it is 0, in one
    multiplication backwards (autograd through the forward's per-coordinate passes makes
    a full-size temporary per coordinate)."""

    generate_vmap_rule = True

    @staticmethod
    def forward(v: Tensor, dim: int) -> Tensor:
        return _norm_forward(v, dim)

    @staticmethod
    def setup_context(ctx, inputs, output) -> None:
        ctx.dim = inputs[1]
        ctx.save_for_backward(inputs[0], output)

    @staticmethod
    def backward(ctx, grad: Tensor):
        v, norm = ctx.saved_tensors
        # grad/|v| is ±inf or NaN only where |v| = 0, where the gradient is 0.
        scale = torch.nan_to_num(grad / norm, nan=0.0, posinf=0.0, neginf=0.0)
        return v * scale.unsqueeze(ctx.dim), None


def safe_norm(v: Tensor, dim: int = -1) -> Tensor:
    """Euclidean norm along ``dim`` whose gradient is 0 (not NaN) where ``v`` is 0.

    ``torch.linalg.vector_norm`` has gradient ``v / |v|``, which is 0/0 at a cusp; every
    speed in torcharc goes through this function so cusps and zero-length pieces stay finite.
    """
    dim = dim % v.ndim if v.ndim else dim
    if v.requires_grad and torch.is_grad_enabled():
        return _SafeNorm.apply(v, dim)
    return _norm_forward(v, dim)


def bernstein_basis(t: Tensor, degree: int) -> Tensor:
    """Bernstein basis ``B_{i,degree}(t)`` for ``i = 0..degree``, shape ``(*t.shape, degree+1)``.

    ``C(d, i)·t^i·(1 - t)^(d - i)``, both powers from one `vander` kernel each: a product of
    non-negative factors, each power within ``i`` roundings, so every value is within
    ``(d + 2)`` roundings of itself (as the triangular recursion, which was measured equal
    against 40-digit references up to degree 20) in six tensor operations where the
    recursion takes ``d²``.
    """
    if degree < 0:
        return torch.zeros(*t.shape, 0, dtype=t.dtype, device=t.device)
    if degree == 0:
        return torch.ones_like(t).unsqueeze(-1)
    up = torch.linalg.vander(t, N=degree + 1)
    down = torch.linalg.vander(1.0 - t, N=degree + 1).flip(-1)
    return up * down * _binomials(degree, t.dtype, t.device, torch.is_grad_enabled())


@cached(maxsize=32)
def _binomials(degree: int, dtype: torch.dtype, device: torch.device, grad: bool) -> Tensor:
    # Made once per degree, dtype and device (`grad` in the key, see `_power_matrix`).
    return torch.tensor([float(math.comb(degree, i)) for i in range(degree + 1)],
                        dtype=dtype, device=device)


def forward_differences(points: Tensor, order: int, dim: int = -2) -> Tensor:
    """``order``-th forward difference of ``points`` along ``dim`` (``torch.diff`` repeated)."""
    return torch.diff(points, n=order, dim=dim) if order > 0 else points


def falling_factorial(n: int, k: int) -> float:
    """``n (n-1) ... (n-k+1)``: the constant in the k-th derivative of a degree-n Bezier."""
    return float(math.perm(n, k)) if k <= n else 0.0


# Up to this degree, Bezier pieces are evaluated in the power basis: one `vander` kernel
# builds [1, u, u², u³] for all queries, where the Bernstein recursion needs a dozen passes,
# and on u ∈ [0, 1] the conversion loses at most a few units in the last place. Higher
# degrees keep the Bernstein basis, whose stability does not degrade with degree.
POWER_BASIS_MAX_DEGREE = 3


@cached(maxsize=16)
def _bernstein_to_power(degree: int) -> tuple[tuple[float, ...], ...]:
    """``M`` with ``Σ_i B_{i,d}(u) c_i = Σ_j u^j (M c)_j``.

    ``M[j][i] = C(d,j) C(j,i) (-1)^(j-i)`` for ``i <= j``, else 0.
    """
    return tuple(
        tuple(float(math.comb(degree, j) * math.comb(j, i) * (-1) ** (j - i)) if i <= j else 0.0
              for i in range(degree + 1))
        for j in range(degree + 1))


def power_coefficients(control: Tensor) -> Tensor:
    """Power-basis coefficients ``a_j`` with ``Σ_j a_j u^j = B(u)``, for degree <= 3.

    Shape: ``control`` ``(..., d+1, D)`` Bezier control points -> ``(..., d+1, D)``.
    """
    m = _power_matrix(control.shape[-2] - 1, control.dtype, control.device,
                      torch.is_grad_enabled())
    return torch.matmul(m, control)


@cached(maxsize=32)
def _power_matrix(degree: int, dtype: torch.dtype, device: torch.device,
                  grad: bool) -> Tensor:
    # Made once per degree, dtype and device: a tensor from Python lists costs more than the
    # product it serves on a small curve. One made without gradients may be an inference
    # tensor (under torch.inference_mode), which autograd cannot save: calls with gradients
    # get their own (`grad` in the key; torch.compile traces is_grad_enabled, not
    # is_inference_mode_enabled).
    return torch.tensor(_bernstein_to_power(degree), dtype=dtype, device=device)


def horner(coef: Tensor, u: Tensor) -> Tensor:
    """``Σ_j a_j u^j`` for per-curve parameters, computed one coordinate at a time.

    Shape: ``coef`` ``(*cb, r, D)``, ``u`` ``(*batch, N)`` (broadcasting batches) ->
    ``(*batch, N, D)``, returned as a transposed view of a ``(*batch, D, N)`` tensor.

    Why that layout: with ``D`` (2 or 3) as the innermost axis every elementwise kernel
    runs over rows of 2–3 numbers and cannot vectorise; with ``N`` innermost each Horner
    step is one fused multiply-add over long contiguous rows, 2–3 times faster, and the
    norms taken later (``‖P'‖``) reduce over an outer axis, which vectorises too.
    """
    r = coef.shape[-2]
    c = coef.transpose(-1, -2).unsqueeze(-1)             # (*cb, D, r, 1)
    uu = u.unsqueeze(-2)                                  # (*batch, 1, N)
    acc = c[..., r - 1, :]
    if r == 1:
        shape = broadcast_shapes(acc.shape, uu.shape)
        return acc.expand(shape).contiguous().transpose(-1, -2)   # a tensor of its own
    for j in range(r - 2, -1, -1):
        acc = torch.addcmul(c[..., j, :], acc, uu)
    return acc.transpose(-1, -2)


def bezier_basis(u: Tensor, control: Tensor) -> tuple[Tensor, Tensor]:
    """A basis at ``u`` and matching coefficients, with ``basis @ coefficients = B(u)``.

    Shape:
        - ``u``: ``(..., N)``; ``control``: Bezier control points ``(..., d+1, D)``.
        - returns ``(basis (..., N, d+1), coefficients (..., d+1, D))``.
    """
    degree = control.shape[-2] - 1
    if degree > POWER_BASIS_MAX_DEGREE:
        return bernstein_basis(u, degree), control
    if degree == 0:
        return torch.ones_like(u).unsqueeze(-1), control
    return torch.linalg.vander(u, N=degree + 1), power_coefficients(control)
