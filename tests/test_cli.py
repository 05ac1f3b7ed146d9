"""Every command line: help text for every option, the common options, one-line errors for a missing extra."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest
from _cli import ROOT, run_cli

CLIS = {
    "compare": ["-m", "baselines.compare"],
    "compare wrapper": ["scripts/compare.py"],
    "benchmark": ["-m", "baselines.benchmark"],
    "train": ["-m", "baselines.train"],
    "paper 1": ["scripts/reproduce_paper1_pendulum.py"],
    "paper 2": ["scripts/reproduce_paper2_linear.py"],
    "paper 1 brachiation": ["scripts/reproduce_paper1_brachiation.py"],
    "paper 2 brachiation": ["scripts/reproduce_paper2_brachiation.py"],
    "paper 2 hopper": ["scripts/reproduce_paper2_hopper.py"],
    "bench envs": ["scripts/bench_envs.py"],
    "bench planners": ["scripts/bench_planners.py"],
    "demo": ["scripts/demo.py"],
}
COMMON = ("--fast", "--json PATH", "--out DIR", "--no-figures")


@pytest.fixture(scope="module")
def helps() -> dict[str, str]:
    """``--help`` of every CLI, run in parallel (each in a fresh interpreter, from the repository root)."""
    procs = {
        name: subprocess.Popen(
            [sys.executable, *cmd, "--help"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for name, cmd in CLIS.items()
    }
    out = {}
    for name, p in procs.items():
        stdout, stderr = p.communicate(timeout=120)
        assert p.returncode == 0, f"{name}: {stderr}"
        out[name] = stdout
    return out


def _options_without_help(text: str) -> list[str]:
    """Option lines of an argparse help with no help text on that line or an indented next line."""
    lines = text.split("options:", 1)[1].split("\n\n", 1)[0].splitlines()
    bare = []
    for i, line in enumerate(lines):
        m = re.match(r"^  (-\S.*?)(\s{2,}\S.*)?$", line)
        if not m:
            continue
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        if m.group(2) is None and not re.match(r"^\s{6,}\S", nxt):
            bare.append(m.group(1))
    return bare


@pytest.mark.parametrize("name", list(CLIS))
def test_help_documents_every_option_and_the_common_ones(helps, name):
    text = helps[name]
    assert _options_without_help(text) == []
    for opt in COMMON:
        assert opt in text, f"{name}: no {opt}"


@pytest.mark.parametrize("name", ["compare", "benchmark", "paper 1", "paper 2", "bench envs", "bench planners", "demo"])
def test_help_lists_the_figures(helps, name):
    assert "figures written to --out" in helps[name] and ".png" in helps[name]


def test_train_help_says_where_models_go(helps):
    text = helps["train"]
    assert "outputs/models" in text and "baselines/models" in text


def test_missing_matplotlib_is_a_note_after_the_table(tmp_path):
    res = run_cli("scripts/demo.py", "--out", str(tmp_path), block=("matplotlib",))
    assert res.returncode == 0, res.stderr
    assert "PD + feedforward" in res.stdout  # the table
    assert res.stderr.strip() == 'note: no figures: matplotlib is not installed (pip install -e ".[render]")'
    assert not (tmp_path / "demo.png").exists()


def test_train_without_torch_is_a_one_line_error(tmp_path):
    res = run_cli("baselines.train", "--env", "vsa_envs/PendulumTrack-v0", "--algo", "sac", "--out", str(tmp_path),
                  block=("torch",))  # fmt: skip
    assert res.returncode == 2
    assert res.stderr.strip() == 'error: training needs torch (not installed): pip install -e ".[rl]"'


def test_reporting_needs_no_torch_nor_matplotlib():
    code = "import sys, baselines.reporting, baselines.compare, baselines.benchmark, baselines.stats; " \
           "print(sorted({'torch', 'stable_baselines3', " \
           "'matplotlib', 'tqdm'} & set(sys.modules)))"  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_scripts_is_not_an_installed_package():
    out = subprocess.run(
        [sys.executable, "-c", "import importlib.util as u; print(u.find_spec('scripts'))"],
        cwd="/",
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.strip() == "None"


@pytest.mark.parametrize("script", sorted(p.name for p in (ROOT / "scripts").glob("*.py") if p.name != "__init__.py"))
def test_help_never_runs_a_job(script: str) -> None:
    """``--help`` of every script prints its usage and exits 0 at once (``example_own_robot.py --help`` once ran the
    example)."""
    p = subprocess.run([sys.executable, f"scripts/{script}", "--help"], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith("usage:") and "planned J" not in p.stdout
