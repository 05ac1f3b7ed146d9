"""The README's code runs as written, and its comparison excerpt is what the command prints.

* every ```python block is executed (in order, in one namespace, from the repository root);
* every ```bash block carries a marker on the line before it: ``<!-- readme-test: run -->`` (run here,
  each line a command) or ``<!-- readme-test: skip (reason) -->`` (installs, trains or takes over 30 s);
* the table between ``<!-- readme-excerpt: ... -->`` and ``<!-- /readme-excerpt -->`` has the header the
  comparison prints, and (slow test) each of its rows is a line of ``vsa-compare --quick``'s output.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys

import pytest
from _cli import ROOT

README = (ROOT / "README.md").read_text()
BLOCK = re.compile(r"(?:<!-- readme-test: (?P<marker>[^>]*?) -->\n)?```(?P<lang>\w+)\n(?P<code>.*?)```", re.S)
BLOCKS = [(m["lang"], m["marker"], m["code"]) for m in BLOCK.finditer(README)]
EXCERPT = re.search(r"<!-- readme-excerpt: [^>]*-->\n(.*?)<!-- /readme-excerpt -->", README, re.S)


def test_python_blocks_run(monkeypatch):
    monkeypatch.chdir(ROOT)
    blocks = [code for lang, marker, code in BLOCKS if lang == "python" and not (marker or "").startswith("skip")]
    assert blocks, "no python block in README.md"
    namespace: dict = {"__name__": "__readme__"}
    for code in blocks:
        exec(compile(code, "README.md", "exec"), namespace)


def test_every_bash_block_is_marked():
    for lang, marker, code in BLOCKS:
        if lang == "bash":
            assert marker == "run" or re.fullmatch(r"skip \(.+\)", marker or ""), f"unmarked bash block:\n{code}"


def _commands(code: str) -> list[list[str]]:
    out = []
    for line in code.splitlines():
        line = line.split("  #", 1)[0].strip()
        if line:
            argv = shlex.split(line)
            if argv[0] == ".venv/bin/python":
                argv[0] = sys.executable
            out.append(argv)
    return out


@pytest.mark.parametrize(
    "argv", [a for lang, marker, code in BLOCKS if lang == "bash" and marker == "run" for a in _commands(code)]
)
def test_bash_blocks_marked_run(argv, tmp_path):
    # outputs the README names land in outputs/ (untracked); run with the repository as the working dir
    env = dict(os.environ, MPLBACKEND="Agg")
    res = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr


def _excerpt_lines() -> list[str]:
    assert EXCERPT, "README.md has no readme-excerpt"
    return [line for line in EXCERPT.group(1).splitlines() if line.strip()]


def test_excerpt_has_the_printed_layout():
    from baselines.compare import ALL_AGENTS, README_CONDITIONS, table_header

    lines = _excerpt_lines()
    assert lines[:2] == table_header(ALL_AGENTS)
    assert {line.split(" | ")[1] for line in lines[2:]} == set(README_CONDITIONS)


@pytest.mark.slow
def test_excerpt_is_what_the_command_prints(tmp_path):
    pytest.importorskip("stable_baselines3")
    res = subprocess.run(
        [sys.executable, "-m", "scripts.compare", "--quick", "--out", str(tmp_path), "--no-figures", "--no-progress"],
        cwd=ROOT,
        env=dict(os.environ, MPLBACKEND="Agg"),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr
    printed = set(res.stdout.splitlines())
    missing = [line for line in _excerpt_lines() if line not in printed]
    assert not missing, "README rows not in the output:\n" + "\n".join(missing) + "\n\noutput:\n" + res.stdout
