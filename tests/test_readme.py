"""The README's code runs as written, and its headline comparison table is what the benchmark command writes.

* every ```python block is executed (in order, in one namespace, from the repository root);
* every ```bash block carries a marker on the line before it: ``<!-- readme-test: run -->`` (run here,
  each line a command) or ``<!-- readme-test: skip (reason) -->`` (installs, trains or takes over 30 s);
* the headline table between ``<!-- benchmark-table: quick ... -->`` and ``<!-- /benchmark-table -->`` has the
  layout ``vsa-benchmark quick --readme README.md`` writes, and (slow test) is what that command writes from a
  fresh run of the quick config.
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
TABLE_RE = re.compile(r"<!-- benchmark-table: quick [^\n]*-->\n.*?<!-- /benchmark-table -->\n", re.S)
TABLE = TABLE_RE.search(README)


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


def _table() -> str:
    assert TABLE, "README.md has no '<!-- benchmark-table: quick ... -->' block"
    return TABLE.group(0)


def test_headline_table_has_the_generated_layout():
    from baselines.benchmark import README_BEGIN, README_END, README_HEADER, REPORT_COPY, load_config
    from baselines.compare import AGENT_LABELS

    lines = _table().splitlines()
    assert lines[0] == README_BEGIN.format(name="quick", command="vsa-benchmark quick --readme README.md")
    assert lines[-1] == README_END and tuple(lines[3:5]) == README_HEADER
    assert f"[{REPORT_COPY.format(name='quick')}]" in lines[1] and (ROOT / REPORT_COPY.format(name="quick")).exists()
    config = load_config("quick")
    want = [(e.split("/")[-1], AGENT_LABELS[a]) for e in config.envs for a in config.agents]
    assert [tuple(line.split(" | ")[:2]) for line in lines[5:-1]] == [(f"| {e}", a) for e, a in want]


@pytest.mark.slow
def test_headline_table_is_what_the_command_writes(tmp_path):
    pytest.importorskip("stable_baselines3")
    readme = tmp_path / "README.md"
    readme.write_text(README)
    res = subprocess.run(
        [sys.executable, "-m", "baselines.benchmark", "quick", "--out", str(tmp_path / "run"), "--readme", str(readme),
         "--no-figures", "--no-progress"],
        cwd=ROOT,
        env=dict(os.environ, MPLBACKEND="Agg"),
        capture_output=True,
        text=True,
        timeout=900,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    fresh = TABLE_RE.search(readme.read_text())
    assert fresh, res.stdout
    assert fresh.group(0) == _table(), "README's table:\n" + _table() + "\nfresh run's:\n" + fresh.group(0)


# --- the top part: what a Gymnasium / SB3 user reads first ----------------------------------------------------------
TOP = README.split("\n## Install details\n", 1)[0]
ENV_ROW = re.compile(r"^\| `(?P<id>vsa_envs/[^`]+)` \| [^|]+ \| `Box\((?P<obs>[^)]*)\)` \| `Box\((?P<act>[^)]*)\)` \| "
                     r"\[docs\]\((?P<page>[^)]+)\) \|$", re.M)  # fmt: skip


def test_top_part_is_under_80_lines():
    assert "\n## Install details\n" in README
    assert len(TOP.splitlines()) < 80, f"the README's top part has {len(TOP.splitlines())} lines"


def test_env_table_has_every_id_with_its_spaces_and_page():
    import gymnasium as gym

    import vsa_envs  # noqa: F401

    rows = list(ENV_ROW.finditer(TOP))
    assert [r["id"] for r in rows] == [i for i in gym.registry if i.startswith("vsa_envs/")]
    for r in rows:
        env = gym.make(r["id"])
        assert f"{env.observation_space.shape[0]}," == r["obs"] and f"{env.action_space.shape[0]}," == r["act"], r[0]
        assert env.action_space.low.min() == -1 and env.action_space.high.max() == 1  # "Actions are in [-1, 1]"
        env.close()
        assert (ROOT / r["page"]).exists(), r["page"]


def test_env_pages_are_the_docstrings():
    res = subprocess.run([sys.executable, "scripts/write_env_docs.py", "--check"], cwd=ROOT, capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert res.returncode == 0, res.stderr


def test_the_robots_picture_and_every_local_link_exist():
    assert (ROOT / "docs" / "robots.png").exists()
    for target in re.findall(r"\]\(((?:docs|baselines)/[^)#]+)\)", README):
        assert (ROOT / target).exists(), target
    headings = {re.sub(r"[^a-z0-9 -]", "", h.lower()).replace(" ", "-") for h in re.findall(r"^#+ (.+)$", README, re.M)}
    for anchor in re.findall(r"\]\(#([^)]+)\)", README):
        assert anchor in headings, f"#{anchor}: no such heading"
