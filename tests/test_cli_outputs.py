"""Nothing writes into tracked files unless asked (issue 21 item 3): every command's default ``--out`` is under
``outputs/`` (untracked, in ``.gitignore``); the shipped files are written only with an explicit ``--out``."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest
from _cli import ROOT

#: the generators of the tracked docs/ pages (their job, like ``vsa-benchmark --readme``): not checked here
DOC_GENERATORS = ("render_robots.py", "write_env_docs.py")
COMMANDS = {
    "compare": ["-m", "baselines.compare"],
    "benchmark": ["-m", "baselines.benchmark"],
    "train": ["-m", "baselines.train"],
    "tune": ["-m", "baselines.tune"],
    "long run": ["-m", "baselines.long_run"],
    "zoo": ["-m", "baselines.zoo"],
    **{p.stem: [f"scripts/{p.name}"] for p in sorted((ROOT / "scripts").glob("*.py"))
       if p.name not in ("__init__.py", "compare.py", "example_own_robot.py", *DOC_GENERATORS)},
}


@pytest.fixture(scope="module")
def helps() -> dict[str, str]:
    procs = {name: subprocess.Popen([sys.executable, *cmd, "--help"], cwd=ROOT, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True) for name, cmd in COMMANDS.items()}
    out = {}
    for name, p in procs.items():
        stdout, stderr = p.communicate(timeout=180)
        assert p.returncode == 0, f"{name}: {stderr}"
        out[name] = " ".join(stdout.split())
    return out


def test_outputs_is_ignored_by_git() -> None:
    assert subprocess.run(["git", "check-ignore", "-q", "outputs/x"], cwd=ROOT).returncode == 0


@pytest.mark.parametrize("name", list(COMMANDS))
def test_the_default_output_folder_is_under_outputs(helps: dict[str, str], name: str) -> None:
    text = helps[name].split("options:", 1)[1]
    m = re.search(r" --out \S+ (.*?)(?= -[-\w])", text + " --end")
    assert m, f"{name} has no --out option"
    default = re.search(r"\(default:? ([^;)\s]+)", m.group(1))
    assert default and default.group(1).startswith("outputs"), f"{name}: --out {m.group(1)!r}"
