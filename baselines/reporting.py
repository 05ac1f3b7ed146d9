"""Shared plumbing of the command-line tools: options, result tables, JSON, figures, progress, hints.

Every CLI of the project (``vsa-compare`` / ``baselines.compare``, ``baselines.train``, the scripts in
``scripts/``) builds its parser with :func:`parser`, so that they share the conventions

* ``--fast``: coarser settings, same quantities;
* ``--json PATH``: also write the results as JSON records;
* ``--out DIR``: folder for the figures and other files (never a tracked folder by default);
* ``--no-figures``: skip the figures (and matplotlib).

This module needs numpy only (no torch, no SB3, no matplotlib at import): optional dependencies are
imported where they are used, and a missing one ends in a one-line error naming the extra to install
(:func:`require`) or, for figures, a one-line note after the table is printed (:func:`figures_or_note`).
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import shlex
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, TypeVar

__all__ = [
    "EXTRAS",
    "command_line",
    "figure_dir",
    "figures_or_note",
    "fmt_sig",
    "parser",
    "print_table",
    "progress",
    "pyplot",
    "record",
    "rel_diff",
    "require",
    "write_json",
]

T = TypeVar("T")

#: the extra of ``pyproject.toml`` that provides each optional module
EXTRAS = {
    "torch": "rl",
    "stable_baselines3": "rl",
    "tqdm": "rl",
    "rich": "rl",
    "matplotlib": "render",
    "pygame": "render",
    "moviepy": "render",
    "yaml": "rl",
    "sbx": "sbx",
    "jax": "sbx",
    "flax": "sbx",
    "tensorboard": "tensorboard",
    "ray": "ray",
    "optuna": "zoo",
    "rliable": "stats",
}


def install_hint(module: str) -> str:
    extra = EXTRAS.get(module.split(".")[0])
    return f'pip install -e ".[{extra}]"' if extra else f"pip install {module}"


def require(module: str, what: str) -> Any:
    """Import ``module`` or exit with status 2 and ``error: <what> needs <module>: pip install -e ".[extra]"``."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        missing = getattr(exc, "name", None) or module
        print(f"error: {what} needs {missing} (not installed): {install_hint(missing)}", file=sys.stderr)
        raise SystemExit(2) from None


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Description and epilog kept as written; a default shown where it says something (not None /
    False) and the help text does not give it already."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "default" not in text
            and default not in (None, False, argparse.SUPPRESS)
            and action.option_strings
            and action.nargs != 0
        ):
            text += " (default: %(default)s)"
        return text


def parser(
    description: str,
    epilog: str | None = None,
    prog: str | None = None,
    out_default: str | Path = "outputs",
    fast_help: str = "coarser settings for a quick run (same quantities)",
    out_help: str = "folder for the figures",
) -> argparse.ArgumentParser:
    """The common options ``--fast``, ``--json PATH``, ``--out DIR``, ``--no-figures``.

    ``epilog`` is printed after the options in ``--help`` (the index of the figures a script writes); ``out_help``
    says what ``--out`` receives.
    """
    p = argparse.ArgumentParser(prog=prog, description=description, epilog=epilog, formatter_class=_HelpFormatter)
    p.add_argument("--fast", action="store_true", help=fast_help)
    p.add_argument(
        "--json", type=Path, default=None, metavar="PATH", help="also write the results as JSON records to PATH"
    )
    p.add_argument("--out", type=Path, default=Path(out_default), metavar="DIR", help=out_help)
    p.add_argument("--no-figures", action="store_true", help="skip the figures (no matplotlib needed)")
    return p


def command_line(default_prog: str, argv: list[str] | None) -> str:
    """The command line that ran: the real one (``sys.orig_argv``) when ``argv`` is None, else
    ``default_prog`` followed by ``argv`` (a call from Python)."""
    if argv is not None:
        return " ".join([default_prog, shlex.join(argv)]).strip()
    args = list(getattr(sys, "orig_argv", [sys.executable, *sys.argv]))
    if args:
        args[0] = Path(args[0]).name  # python, not the venv's absolute path
    if len(args) > 1 and Path(args[1]).name.startswith("vsa-"):
        args = [Path(args[1]).name, *args[2:]]  # a console script: its name alone
    return shlex.join(args)


def record(case: str, quantity: str, paper: float | None, ours: float, settings: str = "") -> dict[str, Any]:
    """One table row: ``{"case", "quantity", "paper", "ours", "settings"}``."""
    return {
        "case": case,
        "quantity": quantity,
        "paper": None if paper is None else float(paper),
        "ours": float(ours),
        "settings": settings,
    }


def rel_diff(paper: float | None, ours: float) -> float | None:
    if paper is None or paper == 0 or not math.isfinite(ours):
        return None
    return (ours - paper) / abs(paper)


def _fmt(v: float | None) -> str:
    if v is None:
        return "-"
    if v == 0 or 1e-3 <= abs(v) < 1e5:
        return f"{v:.6g}"
    return f"{v:.4e}"


def fmt_sig(v: float, digits: int) -> str:
    """``v`` to ``digits`` significant digits in plain notation: ``21720``, ``250``, ``0.36``, ``6.079``."""
    if not math.isfinite(v):
        return str(v)
    if v == 0:
        return "0"
    r = float(f"{v:.{digits}g}")
    decimals = max(0, digits - 1 - math.floor(math.log10(abs(r))))
    return f"{r:.{decimals}f}"


def print_table(records: list[dict[str, Any]], title: str, paper_column: str = "paper") -> None:
    rows = [
        (
            r["case"],
            r["quantity"],
            _fmt(r["paper"]),
            _fmt(r["ours"]),
            "-" if rel_diff(r["paper"], r["ours"]) is None else f"{100 * rel_diff(r['paper'], r['ours']):+.2f}%",
            r["settings"],
        )
        for r in records
    ]
    head = ("case", "quantity", paper_column, "ours", "rel. diff", "settings")
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(head[:-1])]
    print(f"\n{title}\n")
    line = "  ".join(h.ljust(w) for h, w in zip(head[:-1], widths, strict=True)) + "  " + head[-1]
    print(line)
    print("-" * len(line))
    for row in rows:
        print("  ".join(c.ljust(w) for c, w in zip(row[:-1], widths, strict=True)) + "  " + row[-1])
    print()


def write_json(records: Any, path: Path | None) -> None:
    if path is None:
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(records, indent=2, default=float) + "\n")
    print(f"wrote {path}")


def figure_dir(out: Path) -> Path:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return out


def save_figure(fig: Any, out: Path, name: str, dpi: int = 120) -> Path:
    """Save ``fig`` as ``<out>/<name>`` (the folder made if needed), close it, return the path."""
    path = figure_dir(out) / name
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path


def reproduction_main(
    doc: str,
    figures_help: str,
    fast_help: str,
    run: Callable[[bool], tuple[list[dict[str, Any]], Any]],
    figures: Callable[[Any, Path], list[Path]],
    title: str | Callable[[Any], str],
    argv: list[str] | None = None,
) -> int:
    """The command line every reproduction shares: the common options (:func:`parser`), ``run(fast)`` ->
    ``(records, data)``, the table (``title``, or ``title(data)``), ``--json`` and the figures
    ``figures(data, out)``."""
    args = parser(doc.splitlines()[0], epilog=figures_help, fast_help=fast_help).parse_args(argv)
    recs, data = run(args.fast)
    print_table(recs, title(data) if callable(title) else title)
    write_json(recs, args.json)
    if not args.no_figures:
        figures_or_note(lambda: figures(data, args.out))
    return 0


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (raises ``ModuleNotFoundError`` without matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figures_or_note(make: Callable[[], list[Path]]) -> list[Path]:
    """Run ``make()`` (which draws and saves figures) and print ``saved <path>`` for each; without
    matplotlib print a one-line note naming the extra instead (the tables are already printed)."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        print(f"note: no figures: matplotlib is not installed ({install_hint('matplotlib')})", file=sys.stderr)
        return []
    paths = [p for p in make() if p is not None]
    for path in paths:
        print(f"saved {path}")
    return paths


class _PlainProgress:
    """The fallback of :func:`progress` without tqdm: a line every ~10 % (and at the end)."""

    def __init__(self, iterable: Iterable[T] | None, total: int | None, desc: str) -> None:
        self.iterable, self.total, self.desc, self.n = iterable, total, desc, 0
        self._next, self._t0 = 0.0, time.perf_counter()

    def __iter__(self) -> Iterator[T]:
        for item in self.iterable or ():
            yield item
            self.update()

    def update(self, n: int = 1) -> None:
        self.n += n
        frac = self.n / self.total if self.total else None
        if frac is None or frac >= self._next or self.n == self.total:
            of = f"/{self.total}" if self.total else ""
            print(f"{self.desc}: {self.n}{of} ({time.perf_counter() - self._t0:.0f} s)", file=sys.stderr, flush=True)
            self._next = (frac or 0.0) + 0.1

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:  # the tqdm API: nothing to show
        pass

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def progress(iterable: Iterable[T] | None = None, total: int | None = None, desc: str = "", disable: bool = False):
    """A tqdm progress bar on stderr (``pip install -e ".[rl]"`` provides tqdm), or plain progress
    lines without it. Use as an iterable wrapper or with ``update()``."""
    if total is None and iterable is not None and hasattr(iterable, "__len__"):
        total = len(iterable)  # type: ignore[arg-type]
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return _Silent(iterable) if disable else _PlainProgress(iterable, total, desc)
    interval = 0.1 if sys.stderr.isatty() else 5.0  # a log file gets a line every few seconds, not hundreds
    return tqdm(
        iterable, total=total, desc=desc, disable=disable, leave=False, dynamic_ncols=True, mininterval=interval
    )


class _Silent(_PlainProgress):
    def __init__(self, iterable) -> None:
        super().__init__(iterable, None, "")

    def update(self, n: int = 1) -> None:
        self.n += n
