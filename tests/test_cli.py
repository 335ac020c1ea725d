"""The ``torcharc`` command: parser behaviour and the numbers the demo prints."""

from __future__ import annotations

import contextlib
import io
import os
import re
import subprocess
import sys

import numpy as np
import pytest
import torch
from scipy.integrate import quad

import torcharc
from torcharc import cli
from torcharc.cli import main
from torcharc.demo import DEMO_WAYPOINTS

ROW = re.compile(
    r"^\s*(?P<k>\d+)\s+(?P<a>\([^)]*\))\s+(?P<b>\([^)]*\))\s+(?P<chord>[\d.]+)\s+"
    r"(?P<length>[\d.]+)\s+(?P<t>[\d.]+)\s+(?P<s>[\d.]+)\s*$"
)
TOTAL = re.compile(r"^\s*total\s+(?P<length>[\d.]+)\s+(?P<t>[\d.]+)\s+(?P<s>[\d.]+)\s*$")
FRAMES = re.compile(r"frames of a (?P<n>\d+)-frame animation per segment: at constant t "
                    r"(?P<t>[\d, ]+); at constant speed (?P<s>[\d, ]+)$", re.M)
SPEED = re.compile(r"its speed\s+goes\s+from\s+(?P<min>[\d.]+)\s+to\s+(?P<max>[\d.]+),\s+"
                   r"(?P<times>\d+)\s+times\s+faster")
SURGE = re.compile(r"surge ratio \(max/min speed over (?P<n>\d+) frames.*\): at constant t "
                   r"(?P<ratio>[\d.e+]+), at constant speed (?P<s>[\d.]+)")


# --------------------------------------------------------------------- independent reference
def _uniform_catmull_rom_segments(points: np.ndarray) -> np.ndarray:
    """Bezier controls of the open uniform Catmull-Rom spline, written out from the textbook
    formula ``B1 = P_i + (P_{i+1} - P_{i-1})/6``, ``B2 = P_{i+1} - (P_{i+2} - P_i)/6`` with the
    phantom end points ``2 P_0 - P_1`` and ``2 P_{n-1} - P_{n-2}``."""
    ext = np.vstack([2 * points[0] - points[1], points, 2 * points[-1] - points[-2]])
    segs = []
    for i in range(1, len(ext) - 2):
        p0, p1, p2, p3 = ext[i - 1], ext[i], ext[i + 1], ext[i + 2]
        segs.append([p1, p1 + (p2 - p0) / 6, p2 - (p3 - p1) / 6, p2])
    return np.array(segs)


def _bezier_speed(b: np.ndarray, u):
    """``|dB/du|`` of a cubic Bezier with controls ``b`` (4, D)."""
    u = np.asarray(u)[..., None]
    d = 3 * ((1 - u) ** 2 * (b[1] - b[0]) + 2 * u * (1 - u) * (b[2] - b[1])
             + u**2 * (b[3] - b[2]))
    return np.linalg.norm(d, axis=-1)


def _reference():
    segs = _uniform_catmull_rom_segments(np.array(DEMO_WAYPOINTS, dtype=np.float64))
    m = len(segs)
    lengths = np.array([quad(lambda u, b=b: float(_bezier_speed(b, u)), 0, 1,
                             epsabs=1e-13, epsrel=1e-13, limit=200)[0] for b in segs])
    # Speed in the global t (dt = du / m) on the demo's grid of 10001 values.
    t = np.linspace(0.0, 1.0, 10_001)
    k = np.minimum(np.floor(t * m).astype(int), m - 1)
    u = t * m - k
    speed = m * np.choose(k, [_bezier_speed(b, u) for b in segs])
    return lengths, speed.max() / speed.min()


def _reference_surge(frames: int) -> float:
    """Max/min of the distances between consecutive frames at constant t (t_k = k/(F-1)),
    each distance by scipy quadrature of the Bezier pieces' speed."""
    segs = _uniform_catmull_rom_segments(np.array(DEMO_WAYPOINTS, dtype=np.float64))
    m = len(segs)

    def s_of(t):
        k = min(int(np.floor(t * m)), m - 1)
        done = sum(quad(lambda u, b=b: float(_bezier_speed(b, u)), 0, 1, epsabs=1e-13,
                        epsrel=1e-13)[0] for b in segs[:k])
        return done + quad(lambda u: float(_bezier_speed(segs[k], u)), 0, t * m - k,
                           epsabs=1e-13, epsrel=1e-13)[0]

    steps = np.diff([s_of(t) for t in np.linspace(0.0, 1.0, frames)])
    return steps.max() / steps.min()


def _parse(out):
    rows = [m.groupdict() for line in out.splitlines() if (m := ROW.match(line))]
    total = next(m.groupdict() for line in out.splitlines() if (m := TOTAL.match(line)))
    speed = SPEED.search(out).groupdict() | SURGE.search(out).groupdict()
    return out, rows, total, speed


def _run_demo(*extra):
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        assert main(["demo", *extra]) == 0
    return _parse(buffer.getvalue())


@pytest.fixture(scope="module")
def demo():
    """The default demo's output, parsed: (text, rows, total row, speed line)."""
    return _run_demo()


@pytest.fixture(scope="module")
def reference():
    return _reference()


def _frames(out):
    match = FRAMES.search(out)
    return (int(match["n"]), [int(x) for x in match["t"].split(",")],
            [int(x) for x in match["s"].split(",")])


def _expected_frames(shares: np.ndarray, n: int) -> list[int]:
    """Frames at ``k/(n-1)``, k = 0..n-1, per interval of the cumulative ``shares``; a
    frame on a joint counts for the later interval."""
    edges = np.cumsum(shares)[:-1]
    index = np.searchsorted(edges, np.arange(n) / (n - 1), side="right")
    return np.bincount(index, minlength=len(shares)).tolist()


# --------------------------------------------------------------------------------- demo
def test_demo_prints_consistent_shares(demo):
    out, rows, total, speed = demo
    assert "Catmull-Rom" in out and "alpha = 0" in out
    assert [int(r["k"]) for r in rows] == list(range(1, len(DEMO_WAYPOINTS)))
    t_share = np.array([float(r["t"]) for r in rows])
    s_share = np.array([float(r["s"]) for r in rows])
    lengths = np.array([float(r["length"]) for r in rows])
    # Shares sum to 1, uniform segments share t equally, and the total row agrees.
    assert t_share.sum() == pytest.approx(1.0, abs=2e-4)
    assert s_share.sum() == pytest.approx(1.0, abs=2e-4)
    np.testing.assert_allclose(t_share, 1.0 / len(rows), atol=1e-4)
    assert float(total["t"]) == pytest.approx(1.0, abs=1e-4)
    assert float(total["s"]) == pytest.approx(1.0, abs=1e-4)
    assert float(total["length"]) == pytest.approx(lengths.sum(), abs=2e-4)
    np.testing.assert_allclose(s_share, lengths / lengths.sum(), atol=2e-4)
    # The short first segment takes half of t but a much smaller share of the length.
    assert s_share[0] < t_share[0] / 3
    # The lurch: the speed at constant t varies a lot, and the demo gives one figure for it
    # (its range, the "times faster" and the surge ratio agree to their rounding).
    ratio = float(speed["ratio"])
    assert ratio > 10 and int(speed["times"]) == round(ratio) and int(speed["n"]) == 100
    assert float(speed["max"]) / float(speed["min"]) == pytest.approx(ratio, rel=1.2e-2)
    assert abs(float(speed["s"]) - 1) < 1e-4
    assert len(re.findall(r"max/min", out)) == 1


def test_demo_numbers_match_an_independent_reference(demo, reference):
    _, rows, _, speed = demo
    ref_lengths, _ = reference
    np.testing.assert_allclose([float(r["length"]) for r in rows], ref_lengths, atol=1.5e-4)
    chords = np.linalg.norm(np.diff(np.array(DEMO_WAYPOINTS), axis=0), axis=-1)
    np.testing.assert_allclose([float(r["chord"]) for r in rows], chords, atol=1.5e-4)
    assert float(speed["ratio"]) == pytest.approx(_reference_surge(100), rel=1e-3)


@pytest.mark.parametrize("frames", [None, 7, 1000])
def test_demo_counts_frames_per_segment(demo, reference, frames):
    out = demo[0] if frames is None else _run_demo("--frames", str(frames))[0]
    n, at_t, at_s = _frames(out)
    assert n == (100 if frames is None else frames)
    assert sum(at_t) == sum(at_s) == n
    ref_lengths, _ = reference
    m = len(ref_lengths)
    assert at_t == _expected_frames(np.full(m, 1.0 / m), n)
    # Constant speed: the frames are equally spaced in arc length, so each segment gets
    # its share of the length (reference lengths by scipy quadrature).
    assert at_s == _expected_frames(ref_lengths / ref_lengths.sum(), n)
    if n >= 100:
        assert at_s[0] < at_t[0] / 3


def test_demo_lengths_come_from_the_library(demo):
    # The pieces' lengths are torcharc.arc_length at the breakpoints, differenced: the
    # command line has no quadrature of its own.
    _, rows, total, _ = demo
    curve = torcharc.CatmullRom(torch.tensor(DEMO_WAYPOINTS, dtype=torch.float64), alpha=0.0)
    lengths = torcharc.arc_length(curve, curve.breakpoints).diff(dim=-1)
    assert [r["length"] for r in rows] == [f"{float(x):.4f}" for x in lengths]
    assert total["length"] == f"{float(lengths.sum()):.4f}"
    assert not hasattr(cli, "segment_lengths")


def test_demo_has_no_quadrature_option(capsys):
    assert main(["demo", "--intervals", "4"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("torcharc: unrecognized arguments: --intervals 4")
    assert err.count("\n") == 1


@pytest.mark.parametrize("frames", ["1", "0", "-3"])
def test_demo_rejects_bad_frames(capsys, frames):
    assert main(["demo", "--frames", frames]) == 2
    err = capsys.readouterr().err
    assert err == (f"torcharc demo: argument --frames: must be >= 2, got {frames} "
                   f"(see torcharc demo --help)\n")


def test_demo_rejects_non_integer_frames(capsys):
    assert main(["demo", "--frames", "1.5"]) == 2
    assert "argument --frames: expected an integer, got '1.5'" in capsys.readouterr().err


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_default_tolerance_is_the_librarys(dtype):
    # No tolerance of the command line's own: --tol is unset by default and its help
    # quotes the table's default for each dtype.
    from torcharc.arclength.table import default_table_tol

    args = cli.build_parser().parse_args(["sample", "x.npy", "--dtype", dtype])
    assert args.tol is None and cli._method_options(args) == {}
    text = cli.build_parser()._subparsers._group_actions[0].choices["sample"].format_help()
    assert f"{default_table_tol(getattr(torch, dtype)):g} for {dtype}" in " ".join(text.split())


def test_python_dash_m_runs_the_demo():
    env = {**os.environ, "MPLBACKEND": "Agg"}
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    proc = subprocess.run([sys.executable, "-m", "torcharc", "demo"], capture_output=True,
                          text=True, env=env, cwd=root, stdin=subprocess.DEVNULL, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "share of length" in proc.stdout


# ------------------------------------------------------------------------------- parser
def test_help_exits_zero(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "usage: torcharc" in out and "demo" in out
    assert cli.EXIT_STATUS in out


def test_exit_status_constants_match_their_documentation():
    assert (cli.OK, cli.DATA_ERROR, cli.USAGE_ERROR) == (0, 1, 2)
    for code in (0, 1, 2):
        assert f"\n  {code}  " in cli.EXIT_STATUS


def test_demo_help_exits_zero(capsys):
    assert main(["demo", "--help"]) == 0
    out = capsys.readouterr().out
    assert "--frames" in out and "--gif-frames" in out and "--intervals" not in out


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"torcharc {torcharc.__version__}"


def test_unknown_command_fails(capsys):
    assert main(["no-such-command"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("torcharc: argument COMMAND: invalid choice: 'no-such-command'")
    assert err.count("\n") == 1


def test_unknown_option_fails(capsys):
    assert main(["demo", "--no-such-option"]) == 2
    err = capsys.readouterr().err
    assert "unrecognized arguments: --no-such-option" in err and err.count("\n") == 1


def test_no_command_prints_help_and_fails(capsys):
    assert main([]) == 2
    assert "usage: torcharc" in capsys.readouterr().err


def test_docs_give_the_exit_status_of_the_help():
    """docs/motion.md's table of exit statuses says what every command's --help says."""
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "docs" / "motion.md").read_text()
    rows = dict(re.findall(r"^\| (\d+) \| (.+?) \|$", text, re.M))
    codes = re.split(r"\n  ?(\d+)  ", cli.EXIT_STATUS.split("\nevery error")[0])[1:]
    helps = dict(zip(codes[::2], codes[1::2], strict=True))
    assert sorted(rows) == sorted(helps) == ["0", "1", "130", "2"]
    for code, meaning in helps.items():
        assert rows[code].replace("`", "") == " ".join(meaning.split()), code
    assert "`torcharc COMMAND: FILE or OPTION: problem`" in text


def test_readme_states_the_figures_the_demo_prints(demo):
    """README.md's demo paragraph and the speed picture's caption give the demo's own
    numbers: half of t on the first segment, its share of the path, the surge, the speed's
    range and L."""
    from pathlib import Path

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    out, rows, total, speed = demo
    paragraph = re.search(r"The demo moves along.*?torcharc-demo/`:", readme, re.S)[0]
    text = " ".join(paragraph.split())
    first = rows[0]
    assert f"({float(first['s']):.0%} of the path)".replace("%", " %") in text
    assert f"{round(float(first['t']) * 100)} % of the animation" in text or (
        float(first["t"]) == 0.5 and "half the animation" in text)
    assert f"surges, {speed['times']} times faster" in text
    caption = " ".join(re.search(r"!\[Speed over animation time:.*?\]", readme, re.S)[0].split())
    assert f"from {speed['min']} to {speed['max']}" in caption
    assert f"L = {float(total['length']):.2f}" in caption
