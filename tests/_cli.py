"""Run a CLI in a fresh interpreter from the repository root, optionally with modules made unimportable
(as on a machine without an extra)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_RUNNER = """
import runpy, sys
blocked = set(sys.argv[1].split(",")) - {""}
class _Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in blocked:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None
sys.meta_path.insert(0, _Block())
kind, target = sys.argv[2], sys.argv[3]
sys.argv = [target, *sys.argv[4:]]
if kind == "module":
    runpy.run_module(target, run_name="__main__", alter_sys=True)
else:
    sys.path.insert(0, str(__import__("pathlib").Path(target).resolve().parent))  # as python <script> does
    runpy.run_path(target, run_name="__main__")
"""


def run_cli(target: str, *args: str, block: tuple[str, ...] = (), timeout: float = 120) -> subprocess.CompletedProcess:
    """``python -m target args`` (``target`` a module) or ``python target args`` (a ``.py`` path).

    Every CLI is quiet (issue 21 item 4): a ``RuntimeWarning`` (an overflow, an invalid value) in its output fails
    the calling test, whatever the command's exit status. And it writes into no tracked file, nor any new file
    outside the git-ignored folders (``outputs/``, caches), unless the test asked it to (issue 21 item 3): ``git
    status`` after the command shows no entry that it did not show before."""
    kind = "path" if target.endswith(".py") else "module"
    before = _git_status()
    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("PYTHONWARNINGS", None)  # Python's default filters: each warning printed once per place
    res = subprocess.run(
        [sys.executable, "-c", _RUNNER, ",".join(block), kind, target, *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    after = _git_status()
    if before is not None and after is not None and after - before:
        raise AssertionError(f"{target} {' '.join(args)} wrote into the checkout: {sorted(after - before)}")
    out = res.stdout + res.stderr
    if "RuntimeWarning" in out:
        at = out.index("RuntimeWarning")
        context = out[max(0, at - 300) : at + 200]
        raise AssertionError(f"{target} {' '.join(args)} printed a RuntimeWarning: ...{context}")
    return res


def _git_status() -> set[str] | None:
    """The entries of ``git status --porcelain`` of the checkout (``None`` outside a git checkout)."""
    try:
        res = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=ROOT,
                             capture_output=True, text=True, timeout=60)  # fmt: skip
    except (OSError, subprocess.TimeoutExpired):
        return None
    return set(res.stdout.splitlines()) if res.returncode == 0 else None
