"""The planners say when numba compiling is what the user waits for (issue 11, part 3): one line on stderr
before the first compile of a process, none once the kernels are compiled or cached; a benchmark run with worker
processes compiles once, in the parent, and says so once (issue 18)."""

from __future__ import annotations

import logging
import os
import subprocess
import sys

import numpy as np
import pytest
from _cli import ROOT

from planners import _kernels

pytestmark = pytest.mark.skipif(not _kernels.HAVE_NUMBA, reason="numba is not installed")

_CODE = """
from planners._kernels import compile_pending, get_backend
print(compile_pending())
get_backend()
get_backend("numba")
get_backend("python")
"""


def test_an_empty_cache_is_announced_once_on_stderr(tmp_path):
    # a fresh interpreter and an empty numba cache: nothing is compiled (get_backend only announces)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", _CODE], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=60, check=True)  # fmt: skip
    assert out.stdout.strip() == "True"
    assert out.stderr.strip() == _kernels.COMPILE_MESSAGE  # one line, printed by logging's last-resort handler


def test_no_message_once_the_kernels_are_compiled(caplog, monkeypatch):
    from planners import solve, tracking_problem
    from vsa_envs.models import Pendulum
    from vsa_envs.primitives import PeriodicPrimitive
    from vsa_envs.tasks import PeriodicTrackingTask

    task = PeriodicTrackingTask(PeriodicPrimitive.sine(0.5, 2.0), Q=np.eye(2), R=np.eye(1), state_dim=2)
    solve(tracking_problem(Pendulum(), task, integrator="euler"))  # compiles (or loads) the kernels
    monkeypatch.setattr(_kernels, "_compile_checked", False)
    caplog.clear()  # (the solve above may have announced a compile)
    with caplog.at_level(logging.WARNING, logger="planners"):
        assert not _kernels.compile_pending()
        _kernels.get_backend()
    assert _kernels.COMPILE_MESSAGE not in caplog.text


def test_the_numpy_backend_is_never_announced(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    code = "from planners._kernels import get_backend; get_backend('python')"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=60, check=True)  # fmt: skip
    assert out.stderr.strip() == ""


_BENCHMARK = """
import sys
from baselines import benchmark as bm

if __name__ == "__main__":
    cfg = bm.parse_config({"name": "two", "envs": ["vsa_envs/PendulumVSA-v0"], "agents": ["zero"], "seeds": [0, 1],
                           "episodes": 1, "conditions": {"nominal": [0]}})
    summary, rows = bm.run_benchmark(cfg, sys.argv[1], workers=2, show_progress=False, log=lambda m: None)
    print(len(rows))
"""


def test_a_benchmark_run_compiles_once_and_says_so_once(tmp_path):
    # issue 18: the parent compiles (warm_up) before the worker processes start, and they load from the cache
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    script = tmp_path / "run.py"
    script.write_text(_BENCHMARK)
    out = subprocess.run([sys.executable, str(script), str(tmp_path / "out")], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=600, check=True)  # fmt: skip
    assert out.stdout.split()[-1] == "2"  # two cells, one episode each, one per worker
    lines = [line for line in out.stderr.splitlines() if "compiling" in line]
    assert len(lines) == 1 and lines[0].startswith("vsa_envs: compiling the vsa_pendulum step"), out.stderr
