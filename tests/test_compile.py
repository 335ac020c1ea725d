"""The table path under ``torch.compile`` (inductor on CPU) and under ``torch.func.vmap``.

The compiled check builds an :class:`~torcharc.ArcLengthTable`, looks up ``t(s)`` and
``s(t)`` and evaluates the curve, all inside one compiled function, and compares every
result with eager mode; then it calls the compiled function again on new control points of
the same shapes, which must not reuse stale values. Inductor on CPU generates C++: without a
working compiler the test is skipped, with the reason.
"""

from __future__ import annotations

import functools

import pytest
import torch
from torch.func import functional_call, vmap

import torcharc

F64 = torch.float64


@functools.lru_cache(maxsize=1)
def _cpp_compiler_problem() -> str | None:
    """``None`` if inductor finds a C++ compiler that builds, else why not."""
    try:
        from torch._inductor import cpp_builder

        cxx = cpp_builder.get_cpp_compiler()
    except Exception as err:  # any failure here means inductor cannot build kernels
        return f"inductor cannot find a C++ compiler: {err}"
    try:
        torch.compile(lambda x: x * 2.0 + 1.0, backend="inductor")(torch.ones(3))
    except Exception as err:
        return f"inductor could not build a kernel with {cxx}: {type(err).__name__}: {err}"
    finally:
        torch._dynamo.reset()
    return None


def _skip_without_compiler() -> None:
    problem = _cpp_compiler_problem()
    if problem is not None:
        pytest.skip(f"inductor on CPU needs a working C++ compiler (g++/clang, or $CXX): "
                    f"{problem}")


@pytest.fixture(autouse=True)
def _fresh_dynamo():
    torch._dynamo.reset()
    yield
    torch._dynamo.reset()


def _control(scale: float = 1.0) -> torch.Tensor:
    # two cubic BezierSplines of two segments each, gently curved (no slow points)
    base = torch.tensor([[0.0, 0.0], [1.0, 1.0], [2.0, 1.5], [3.0, 1.0], [4.0, 0.0],
                         [5.0, -0.5], [6.0, 0.0]], dtype=F64)
    return torch.stack([base, base * torch.tensor([1.0, -0.7], dtype=F64)]) * scale


def table_path(control: torch.Tensor, u: torch.Tensor, t: torch.Tensor):
    """Build, look up, evaluate: the table path of a training or animation loop."""
    curve = torcharc.BezierSpline(control)
    table = torcharc.ArcLengthTable(curve, size=8)
    t_of_u = table.t_of_s(u, normalized=True)
    return table.s, table.length, t_of_u, table.s_of_t(t), curve(t_of_u)


@pytest.mark.slow
def test_table_path_compiled_matches_eager():
    _skip_without_compiler()
    u = torch.linspace(0.0, 1.0, 7, dtype=F64)
    t = torch.tensor([0.0, 0.2, 0.5, 0.9, 1.0], dtype=F64)
    compiled = torch.compile(table_path, backend="inductor")
    for scale in (1.0, 1.7):                       # new values, same shapes: no stale results
        control = _control(scale)
        expected = table_path(control, u, t)
        got = compiled(control, u, t)
        for name, a, b in zip(("s_k", "L", "t(u)", "s(t)", "points"), got, expected,
                              strict=True):
            assert a.shape == b.shape and a.dtype == b.dtype, name
            torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12, msg=name)
    # and the values are right, not only equal: L scales with the control points
    torch.testing.assert_close(got[1], 1.7 * table_path(_control(), u, t)[1], rtol=1e-12,
                               atol=0)


def test_vmap_over_curve_evaluation_matches_batch():
    """``vmap`` over control points works for evaluating a curve (no data-dependent checks)."""
    control = _control()
    t = torch.linspace(0.0, 1.0, 9, dtype=F64)
    curve = torcharc.BezierSpline(control[0])

    def points(c):
        return functional_call(curve, {"control_points": c}, (t,))

    torch.testing.assert_close(vmap(points)(control), torcharc.BezierSpline(control)(t),
                               rtol=0, atol=0)


def test_vmap_table_path_error_names_batch_dimensions():
    """Under vmap the table path must say to use batch dimensions instead."""
    u = torch.linspace(0.0, 1.0, 5, dtype=F64)

    def lookup(c):
        return torcharc.ArcLengthTable(torcharc.BezierSpline(c), size=8).t_of_s(
            u, normalized=True)

    with pytest.raises(TypeError, match=r"torch\.func\.vmap.*batch dimensions"):
        vmap(lookup)(_control())


def test_batch_dimension_is_the_alternative_to_vmap():
    """What vmap would compute, the batch dimension computes: per-curve results agree."""
    u = torch.linspace(0.0, 1.0, 5, dtype=F64)
    t = torch.tensor([0.3, 0.8], dtype=F64)
    batched = table_path(_control(), u, t)
    for i, control in enumerate(_control()):
        alone = table_path(control, u, t)
        for a, b in zip(alone, batched, strict=True):
            torch.testing.assert_close(a, b[i], rtol=1e-13, atol=1e-13)
