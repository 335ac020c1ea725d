"""Regression tests of the seams between entry points: methods, tables and piece grids."""

from __future__ import annotations

import pytest
import torch

import torcharc
from torcharc import methods
from torcharc.geometry import closest_point, rotation_minimizing_frame

F64 = torch.float64


def _batched_breakpoints_curve():
    ctrl = torch.randn(2, 5, 3, generator=torch.Generator().manual_seed(0), dtype=F64)
    curve = torcharc.reparametrize(torcharc.CatmullRom(ctrl))
    assert curve.breakpoints.shape == (2, 5)              # per-curve breakpoints
    return curve, ctrl


def test_motion_on_curves_with_batched_breakpoints_matches_each_curve_alone():
    curve, ctrl = _batched_breakpoints_curve()
    t = torch.linspace(0.0, 1.0, 9, dtype=F64)
    frames = rotation_minimizing_frame(curve, t)
    queries = torch.randn(2, 4, 3, generator=torch.Generator().manual_seed(1), dtype=F64)
    closest = closest_point(curve, queries)
    anim = torcharc.animate(curve, torcharc.Ease(1.0), fps=8)
    assert frames.normal.shape == (2, 9, 3) and closest.t.shape == (2, 4)
    assert anim.positions.shape == (2, 9, 3)
    for i in range(2):
        alone = torcharc.reparametrize(torcharc.CatmullRom(ctrl[i]))
        torch.testing.assert_close(rotation_minimizing_frame(alone, t).normal, frames.normal[i])
        torch.testing.assert_close(closest_point(alone, queries[i]).point, closest.point[i])
        torch.testing.assert_close(torcharc.animate(alone, torcharc.Ease(1.0), fps=8).positions,
                                   anim.positions[i])


def test_piece_grid_keeps_every_edge_and_the_batch():
    edges = torch.tensor([[0.0, 0.25, 1.0], [0.0, 0.5, 1.0]], dtype=F64)
    grid = torcharc.arclength.pieces.piece_grid(edges, 4)
    assert grid.shape == (2, 9)
    torch.testing.assert_close(grid[:, ::4], edges)
    assert bool((grid.diff(dim=-1) > 0).all())


# ------------------------------------------------------------------ options that do not apply
def _bezier(dtype=F64, batch=()):
    ctrl = torch.tensor([[0.0, 0.0], [1.0, 2.0], [3.0, -1.0], [4.0, 0.5]], dtype=dtype)
    return torcharc.Bezier(ctrl.expand(*batch, 4, 2).clone())


def test_a_config_validates_its_fields_when_made():
    with pytest.raises(ValueError, match=r"unknown grid 'bogus'; valid choices are "
                                         r"\['auto', 'shared', 'per_query'\]"):
        methods.ODE(grid="bogus")
    with pytest.raises(ValueError, match="rtol must be a positive finite number"):
        methods.ODE(rtol=-1.0)
    with pytest.raises(ValueError, match="unknown solver"):
        methods.ODE(solver="dopri9")
    with pytest.raises(ValueError, match="unknown mode"):
        methods.Table(mode="chords")
    with pytest.raises(ValueError, match="tol applies to mode='integrated' only"):
        methods.Table(mode="chord", tol=1e-3)
    with pytest.raises(TypeError, match="size must be an int"):
        methods.Table(size=2.5)
    with pytest.raises(ValueError, match="nodes must be"):
        methods.Quadrature(nodes=0)
    with pytest.raises(TypeError, match="table must be a methods.Table"):
        methods.Newton(table="big")
    assert methods.Newton(table={"size": 16}).table == methods.Table(size=16)


def test_options_that_do_not_apply_are_errors():
    curve = _bezier()
    s = torch.tensor([0.5, 1.0], dtype=F64)
    table = torcharc.ArcLengthTable(curve)
    with pytest.raises(ValueError, match="unknown grid"):
        torcharc.arc_length(curve, method="ode", grid="bogus")
    with pytest.raises(ValueError, match=r"option\(s\) \['grid'\] apply to inversion only"):
        torcharc.arc_length(curve, method="ode", grid="shared")
    with pytest.raises(ValueError, match="method 'ode' does not use one"):
        torcharc.invert(curve, s, method="ode", table=table)
    with pytest.raises(ValueError, match="method 'quadrature' does not use one"):
        torcharc.arc_length(curve, table=table)
    with pytest.raises(ValueError, match=r"option\(s\) \['size'\] configure a table to build"):
        torcharc.invert(curve, s, table=table, size=3)
    with pytest.raises(ValueError, match=r"configure a table to build"):
        torcharc.sample_constant_speed(curve, 5, table=table, tol=1e-6)
    with pytest.raises(TypeError, match=r"unknown option\(s\) \['iterations'\] for method "
                                        r"'table'"):
        torcharc.invert(curve, s, iterations=3)
    with pytest.raises(TypeError, match="does not invert arc length"):
        methods.Quadrature().invert(curve, s, shared=True, normalized=False, wrap=False)


# ------------------------------------------------------------------ a table knows its curve
def test_a_table_of_another_curve_is_refused():
    line = torcharc.Bezier(torch.tensor([[0.0, 0.0], [10.0, 0.0]], dtype=F64))
    other = torcharc.ArcLengthTable(_bezier())
    u = torch.linspace(0, 1, 5, dtype=F64)
    with pytest.raises(ValueError, match="table= was built for another curve"):
        torcharc.sample_constant_speed(line, 5, table=other)
    # Its own table gives the evenly spaced points.
    points, _ = torcharc.sample_constant_speed(line, 5, table=torcharc.ArcLengthTable(line))
    torch.testing.assert_close(points[:, 0], 10 * u)
    for method in ("table", "newton"):
        with pytest.raises(ValueError, match="built for another curve"):
            torcharc.invert(line, u, normalized=True, method=method, table=other)
    with pytest.raises(ValueError, match="built for another curve"):
        torcharc.arc_length(line, method="table", table=other)


def test_a_table_follows_its_curve_batch_dtype_and_device():
    batched = _bezier(batch=(3,))
    with pytest.raises(ValueError, match="built for another curve"):
        torcharc.invert(batched, [0.5], table=torcharc.ArcLengthTable(_bezier()))
    curve = _bezier()
    table = torcharc.ArcLengthTable(curve)
    curve.to(torch.float32)                               # the table was left in float64
    with pytest.raises(ValueError, match=r"table= has dtype torch.float64 but its curve now "
                                         r"has torch.float32"):
        torcharc.invert(curve, torch.tensor([0.5]), table=table)
    table.to(torch.float32)                               # moved with it: accepted again
    assert torcharc.invert(curve, torch.tensor([0.5]), table=table).dtype == torch.float32


def test_an_arc_length_curve_moves_its_table_and_length():
    q = torcharc.reparametrize(_bezier())
    names = dict(q.named_buffers())
    assert "table.s" in names and "length" in names
    q = q.to(torch.float32)
    assert q.table.t.dtype == q.table.s.dtype == q.length.dtype == torch.float32
    u = torch.linspace(0, 1, 5)
    out = q(u)
    assert out.dtype == torch.float32
    torch.testing.assert_close(out.double(), torcharc.reparametrize(_bezier())(u.double()),
                               rtol=1e-6, atol=1e-6)
    assert "table.t" in q.state_dict()


def test_an_ode_arc_length_curve_has_no_table():
    q = torcharc.reparametrize(_bezier(), method="ode")
    assert q.table is None and q.length.shape == ()
    torch.testing.assert_close(q.length, torcharc.arc_length(_bezier()))


def _import_target(node, package: str) -> str:
    """The absolute module name a ``from ... import`` statement in ``package`` reads from."""
    if not node.level:
        return node.module or ""
    base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
    return f"{base}.{node.module}" if node.module else base


def _import_graph() -> dict[str, set[str]]:
    """Module-level imports between torcharc's modules (function-level ones are lazy and
    not counted): ``{module: {modules it imports}}``."""
    import ast

    names = _torcharc_modules()
    graph = {}
    for name, (path, is_package) in names.items():
        package = name if is_package else name.rpartition(".")[0]
        edges = set()
        for node in ast.parse(path.read_text()).body:        # top level only
            if isinstance(node, ast.ImportFrom):
                target = _import_target(node, package)
                for alias in node.names:
                    full = f"{target}.{alias.name}"
                    edges.add(full if full in names else target)
            elif isinstance(node, ast.Import):
                edges.update(a.name for a in node.names)
        graph[name] = {e for e in edges if e in names and e != name}
    return graph


def test_no_import_cycles_and_entry_points_above_the_method_configs():
    """Regression: ``arc_length`` and ``invert`` lived below ``methods.py`` and imported it
    back (``invert``'s import only worked because it met a half-loaded module). The public
    entry points are in ``torcharc.entry``, above the configs; no module-level import
    cycle is left, and no module below ``entry`` imports it."""
    graph = _import_graph()
    state: dict[str, int] = {}
    cycles = []

    def visit(node, path):
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycles.append(path[path.index(nxt):] + [nxt] if nxt in path else [node, nxt])
            elif nxt not in state:
                visit(nxt, [*path, nxt])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    # The package namespaces re-export; only modules (not __init__ files) form the layers.
    real = [c for c in cycles if not any(m in ("torcharc",) for m in c)]
    assert not real, f"import cycles: {real}"

    def below(module):
        seen, todo = set(), [module]
        while todo:
            for nxt in graph[todo.pop()]:
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        return seen

    assert "torcharc.methods" in below("torcharc.entry")
    assert "torcharc.entry" not in below("torcharc.methods")
    for module in ("torcharc.arclength.table", "torcharc.inverse.newton",
                   "torcharc.inverse.ode", "torcharc.arclength.ode", "torcharc.curves.base"):
        assert "torcharc.entry" not in below(module), module
        assert "torcharc.methods" not in below(module), module


@pytest.mark.slow
def test_every_module_imports_first_in_a_fresh_interpreter():
    """Each module imported before any other (where a cycle would meet a half-loaded
    module), all in one fresh interpreter per ordering: sorted, then reversed."""
    import subprocess
    import sys

    modules = sorted(_import_graph())
    script = ("import importlib, sys\n"
              "for name in sys.argv[1:]:\n"
              "    for m in [k for k in sys.modules if k.startswith('torcharc')]:\n"
              "        del sys.modules[m]\n"
              "    importlib.import_module(name)\n")
    out = subprocess.run([sys.executable, "-c", script, *modules], capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]


# ------------------------------------------------------------------ no private names across modules
# Documented exceptions, ``"module: owner.name"`` (none today): add one only with the reason.
PRIVATE_NAME_EXCEPTIONS: set[str] = set()


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _private_uses(module: str, is_package: bool, source: str, modules: set[str]) -> list[str]:
    """``"module: owner.name"`` for each leading-underscore name of another torcharc module
    that ``source`` imports (``from .x import _name``) or reads through an imported name
    (``x._name``, ``Class._name``). Private modules (``torcharc._validation``) are the
    package's shared homes: importing them is fine, reading their private names is not."""
    import ast

    package = module if is_package else module.rpartition(".")[0]
    tree = ast.parse(source)
    bound, found = {}, []
    for node in ast.walk(tree):                           # function-level imports too
        if isinstance(node, ast.ImportFrom):
            target = _import_target(node, package)
            if target.split(".")[0] != "torcharc":
                continue
            for alias in node.names:
                full = f"{target}.{alias.name}"
                if _private(alias.name) and full not in modules and target != module:
                    found.append(f"{module}: {full}")
                bound[alias.asname or alias.name] = full
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "torcharc":
                    bound[alias.asname or "torcharc"] = alias.name if alias.asname else "torcharc"
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            chain, value = [], node.value
            while isinstance(value, ast.Attribute):
                chain.append(value.attr)
                value = value.value
            if isinstance(value, ast.Name) and value.id in bound:
                owner = ".".join([bound[value.id], *reversed(chain)])
                if owner != module:
                    found.append(f"{module}: {owner}.{node.attr}")
    return found


def _torcharc_modules() -> dict[str, tuple[object, bool]]:
    from pathlib import Path

    root = Path(torcharc.__file__).parent
    out = {}
    for path in root.rglob("*.py"):
        parts = path.relative_to(root.parent).with_suffix("").parts
        is_package = parts[-1] == "__init__"
        out[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return out


def test_the_private_name_scan_finds_each_form():
    modules = {"torcharc", "torcharc.curves", "torcharc.curves.bspline",
               "torcharc.curves.bezier", "torcharc._validation", "torcharc.curves.rational"}
    source = ("from .bspline import _checked_weights, rational_derivatives\n"
              "from . import bspline\n"
              "from .bezier import PiecewiseBezier\n"
              "from .. import _validation\n"
              "import torcharc.curves.bezier as bz\n"
              "def f(x):\n"
              "    from .._validation import _hidden, check_bool\n"
              "    return (bspline._knots(x), PiecewiseBezier._segment_derivative, bz._gather,\n"
              "            _validation._private_helper, _validation.check_bool, x._own,\n"
              "            bspline.__name__)\n")
    found = _private_uses("torcharc.curves.rational", False, source, modules)
    assert sorted(found) == sorted(f"torcharc.curves.rational: {name}" for name in (
        "torcharc.curves.bspline._checked_weights", "torcharc._validation._hidden",
        "torcharc.curves.bspline._knots", "torcharc.curves.bezier.PiecewiseBezier."
        "_segment_derivative", "torcharc.curves.bezier._gather",
        "torcharc._validation._private_helper"))


def test_no_module_reads_another_modules_private_names():
    """Regression: curves/rational.py imported bspline's ``_checked_weights`` and
    ``_rational_derivatives`` (and called ``PiecewiseBezier._segment_derivative``),
    curves/neural.py function.py's ``_batch_shape``: what modules share is public in its
    owning module (or in a shared private module such as ``torcharc._validation``)."""
    modules = _torcharc_modules()
    found = []
    for name, (path, is_package) in sorted(modules.items()):
        found += _private_uses(name, is_package, path.read_text(), set(modules))
    assert sorted(set(found) - PRIVATE_NAME_EXCEPTIONS) == []


# ------------------------------------------------------------------ one curve check
def _curve_takers():
    from torcharc import geometry

    takers = {
        "unit_tangent": lambda c: geometry.unit_tangent(c, [0.5]),
        "curvature": lambda c: geometry.curvature(c, [0.5]),
        "torsion": lambda c: geometry.torsion(c, [0.5]),
        "frenet_frame": lambda c: geometry.frenet_frame(c, [0.5]),
        "up_frame": lambda c: geometry.up_frame(c, [0.5]),
        "rotation_minimizing_frame": lambda c: geometry.rotation_minimizing_frame(c, [0.5]),
        "closest_point": lambda c: closest_point(c, torch.zeros(1, 3, dtype=F64)),
        "arc_length": torcharc.arc_length,
        "ArcLengthTable": torcharc.ArcLengthTable,
    }
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return takers
    from torcharc import plot

    takers.update({"plot_sampling": lambda c: plot.plot_sampling(c, 5),
                   "plot_speeds": lambda c: plot.plot_speeds(c, 5),
                   "save_glide_gif": lambda c: plot.save_glide_gif(c, "unused.gif")})
    return takers


@pytest.mark.parametrize("name", sorted(_curve_takers()))
def test_every_curve_taker_runs_the_one_curve_check(name):
    """Regression: geometry's frames and closest point and the plots checked the curve's
    type themselves (two spellings) and let a curve under ``torch.func.vmap`` through; they
    run ``torcharc._queries.check_curve``, the check the arc-length entry points run."""
    from torch.func import functional_call, vmap

    fn = _curve_takers()[name]
    with pytest.raises(TypeError, match=r"^curve must be a torcharc Curve, got list$"):
        fn([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    control = torch.randn(2, 4, 3, generator=torch.Generator().manual_seed(0), dtype=F64)
    curve = torcharc.BezierSpline(control[0])

    class Call(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.curve = curve

        def forward(self):
            return fn(self.curve)

    call = Call()
    with pytest.raises(TypeError, match=r"the curve's control_points is being transformed by "
                                        r"torch\.func\.vmap.*batch dimensions"):
        vmap(lambda c: functional_call(call, {"curve.control_points": c}, ()))(control)


def test_a_ragged_table_runs_the_one_table_check():
    """Regression: arclength/ragged.py had its own copy of ``check_for``'s messages; a ragged
    table answers with ``ArcLengthTable.check_for``'s, for the batch and for every part."""
    import inspect

    import torcharc.arclength.ragged as ragged

    assert "built for another curve" not in inspect.getsource(ragged)
    data = [torch.rand(3, 2, dtype=F64), torch.rand(5, 2, dtype=F64)]
    curve = torcharc.BezierSpline.ragged(data, degree=2)
    table = methods.Table().build(curve)
    other = torcharc.BezierSpline.ragged([d.clone() for d in data], degree=2)
    with pytest.raises(ValueError, match=r"table= was built for another curve \(RaggedCurve "
                                         r"with batch shape \(2,\)\), not for this RaggedCurve"):
        torcharc.invert(other, [0.5], table=table)
    curve.to(torch.float32)                               # the table was left in float64
    for method in ("table", "newton"):
        with pytest.raises(ValueError, match=r"table= has dtype torch.float64 but its curve "
                                             r"now has torch.float32"):
            torcharc.invert(curve, torch.tensor([0.5]), method=method, table=table)
    table.to(torch.float32)                               # moved with it: accepted again
    t = torcharc.invert(curve, torch.tensor([0.5]), method="newton", table=table)
    assert t.dtype == torch.float32 and t.shape == (2, 1)


def test_the_comparison_report_runs_the_one_curve_check(tmp_path):
    """The report's curves go through ``check_curve`` too (naming the item)."""
    from torcharc.diagnostics import write_comparison_report

    with pytest.raises(TypeError, match=r"^curves\[1\] must be a torcharc Curve, got str$"):
        write_comparison_report([_bezier(), "spline.svg"], tmp_path, plots=False)
    assert not any(tmp_path.iterdir())
