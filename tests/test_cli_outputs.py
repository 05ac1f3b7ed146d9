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


#: quick commands run with their defaults (``--fast`` where they have it, no ``--out``): each must leave ``git
#: status`` as it was and print no RuntimeWarning (:func:`_cli.run_cli` checks both); the slower ones (the paper
#: reproductions with figures, the comparisons, the planner benchmark) in the slow test below, and the others'
#: tests check the same through run_cli with their own arguments
QUICK_RUNS = {
    "tune": ("baselines.tune", "--env", "vsa_envs/PendulumVSA-v0", "--algo", "ppo", "--fast"),
    "example_own_robot": ("scripts/example_own_robot.py",),
    "plot_learning_curves": ("scripts/plot_learning_curves.py", "--fast"),
    "reproduce_paper2_linear": ("scripts/reproduce_paper2_linear.py", "--fast"),
    "reproduce_paper1_pendulum": ("scripts/reproduce_paper1_pendulum.py", "--fast"),
}
SLOW_RUNS = {
    "bench_envs": ("scripts/bench_envs.py", "--fast"),
    "bench_planners": ("scripts/bench_planners.py", "--fast"),
    "reproduce_paper2_hopper": ("scripts/reproduce_paper2_hopper.py", "--fast"),
    "reproduce_paper2_brachiation": ("scripts/reproduce_paper2_brachiation.py", "--fast"),
    "compare": ("baselines.compare", "--fast"),
}


@pytest.mark.parametrize("name", sorted(QUICK_RUNS))
def test_a_quick_run_with_its_defaults_writes_no_tracked_file(name: str) -> None:
    from _cli import run_cli

    res = run_cli(*QUICK_RUNS[name], timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SLOW_RUNS))
def test_a_run_with_its_defaults_writes_no_tracked_file(name: str) -> None:
    from _cli import run_cli

    res = run_cli(*SLOW_RUNS[name], timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
