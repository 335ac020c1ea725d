"""torcharc's shape broadcasting: torch's rule, without torch's first-call import."""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torcharc._validation import broadcast_shapes

shapes = st.lists(st.lists(st.sampled_from([0, 1, 2, 3]), max_size=4), min_size=1, max_size=4)


@settings(deadline=None)             # (torch's first call imports a module)
@given(shapes)
def test_the_same_shape_or_error_as_torch(data):
    try:
        expected = torch.broadcast_shapes(*map(tuple, data))
    except RuntimeError:
        with pytest.raises(RuntimeError, match="do not broadcast"):
            broadcast_shapes(*data)
        return
    assert broadcast_shapes(*data) == expected
    assert isinstance(broadcast_shapes(*data), torch.Size)


def test_a_first_call_does_not_import_torchs_symbolic_shapes():
    """torch.broadcast_shapes imports torch's symbolic-shape module at its first call
    (0.4-0.5 s): a first one-curve call would spend most of its time there."""
    code = ("import sys, torch, torcharc\n"
            "c = torcharc.Bezier(torch.tensor([[0., 0], [1, 2], [3, -1], [4, 1]]))\n"
            "torcharc.sample_constant_speed(c, 101)\n"
            "torcharc.arc_length(torcharc.BezierSpline.ragged([torch.rand(7, 2), "
            "torch.rand(4, 2)], degree=3))\n"
            "print('torch.fx.experimental.symbolic_shapes' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"
