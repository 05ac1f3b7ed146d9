"""Write each registered env's documentation page, ``docs/envs/<EnvName>.md``, from its class docstring.

    python scripts/write_env_docs.py            # (re)writes docs/envs/*.md
    python scripts/write_env_docs.py --check    # exit 1 if a page differs from its env's docstring

The class docstring is the page (Gymnasium's layout: Description, Action Space, Observation Space, Rewards,
Starting State, Episode End, Arguments, Version History; ``help(cls)`` prints the same text); the page adds
the id, the class and the spaces of ``gym.make(id)``. The README's env table links these pages.
"""

from __future__ import annotations

import argparse
import inspect
import sys
from pathlib import Path

import gymnasium as gym

import vsa_envs  # noqa: F401  (registers the ids)

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs" / "envs"


def env_ids() -> list[str]:
    """The registered ``vsa_envs/`` ids, in registration order."""
    return [i for i in gym.registry if i.startswith("vsa_envs/")]


def page(env_id: str) -> str:
    """The markdown page of ``env_id``."""
    env = gym.make(env_id)
    cls = type(env.unwrapped)
    obs, act = env.observation_space, env.action_space
    env.close()
    doc = inspect.getdoc(cls) or ""
    head = (
        f"# `{env_id}`\n\n"
        f"`{cls.__module__}.{cls.__name__}`; observation `{type(obs).__name__}{obs.shape}` {obs.dtype}, action "
        f"`{type(act).__name__}{act.shape}` {act.dtype} in [{act.low.min():g}, {act.high.max():g}].\n\n"
        f"<!-- generated from the class docstring by `python scripts/write_env_docs.py`; edit the docstring, not "
        f"this page -->\n\n"
    )
    return head + doc.strip() + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="compare the pages with the docstrings, write nothing")
    args = p.parse_args(argv)
    stale = []
    for env_id in env_ids():
        path = DOCS / f"{env_id.split('/')[-1]}.md"
        text = page(env_id)
        if args.check:
            if not path.exists() or path.read_text() != text:
                stale.append(path.relative_to(ROOT))
            continue
        DOCS.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        print(f"wrote {path.relative_to(ROOT)}")
    if stale:
        print(f"out of date: {', '.join(map(str, stale))}; run python scripts/write_env_docs.py", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
