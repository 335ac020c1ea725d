"""Start-up cost: ``import torcharc`` and the command line load only what every path needs.

The ODE backend's torchdiffeq (which imports ``scipy.integrate``), plotting, progress bars
and the file-format libraries are imported by the paths that use them, at first use: a
``torcharc --help`` then takes about the time of ``import torch``. Each check runs in a
fresh interpreter, the only place where ``sys.modules`` shows what an import loads.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Imported only by the paths that need them (never at ``import torcharc``).
OPTIONAL = ("torchdiffeq", "scipy", "matplotlib", "tqdm", "svgelements", "fontTools",
            "pygltflib", "imageio", "PIL")

# Prints, as JSON, the optional modules loaded by `import torch` alone and those loaded after
# running BODY: only the second set minus the first is torcharc's doing (torch itself imports
# tqdm, through torch.hub).
_PROBE = """
import json, sys
import torch
optional = {optional!r}
loaded = lambda: sorted(m for m in optional if m in sys.modules)
by_torch = loaded()
{body}
print(json.dumps({{"by_torch": by_torch, "after": loaded()}}))
"""


def _loaded_by(body: str) -> tuple[list[str], list[str]]:
    """The optional modules ``import torch`` loads, and those loaded after ``body`` runs."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    code = _PROBE.format(optional=OPTIONAL, body=body)
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    return result["by_torch"], result["after"]


def test_import_loads_no_optional_module():
    by_torch, after = _loaded_by("import torcharc\nassert torcharc.arc_length")
    assert sorted(set(after) - set(by_torch)) == []


def test_help_loads_no_optional_module():
    """``python -m torcharc --help``, run the way ``-m`` runs it, in the same interpreter."""
    body = ("import runpy\n"
            "sys.argv = ['torcharc', '--help']\n"
            "try:\n"
            "    runpy.run_module('torcharc', run_name='__main__', alter_sys=True)\n"
            "except SystemExit as stop:\n"
            "    assert stop.code in (0, None), stop.code\n")
    by_torch, after = _loaded_by(body)
    assert sorted(set(after) - set(by_torch)) == []


@pytest.mark.parametrize("module", ["torchdiffeq", "scipy"])
def test_ode_backend_imports_torchdiffeq_at_first_use(module):
    """The lazy import still works: an arc length by torchdiffeq loads it (and checks a
    circle's length against 2πr)."""
    body = ("import math, torcharc\n"
            "from torcharc import methods\n"
            "L = torcharc.arc_length(torcharc.Circle(radius=torch.tensor(2.0, "
            "dtype=torch.float64)),\n"
            "                        method=methods.ODE(backend='torchdiffeq'))\n"
            "assert abs(float(L) - 4 * math.pi) < 1e-8, float(L)\n")
    _, after = _loaded_by(body)
    assert module in after
