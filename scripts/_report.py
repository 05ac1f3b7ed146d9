"""Shared plumbing of the reproduction and benchmark scripts: command line, result table, JSON, figures."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # allow ``python scripts/<name>.py`` from a source checkout
    sys.path.insert(0, str(ROOT))


def parser(description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--fast", action="store_true", help="coarser settings for a quick run (same quantities)")
    p.add_argument("--out", type=Path, default=Path("outputs"), help="folder for the PNG figures (default outputs/)")
    p.add_argument("--json", type=Path, default=None, help="also write the table as JSON records to this path")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    return p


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


def print_table(records: list[dict[str, Any]], title: str) -> None:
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
    head = ("case", "quantity", "paper", "ours", "rel. diff", "settings")
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(head[:-1])]
    print(f"\n{title}\n")
    line = "  ".join(h.ljust(w) for h, w in zip(head[:-1], widths, strict=True)) + "  " + head[-1]
    print(line)
    print("-" * len(line))
    for row in rows:
        print("  ".join(c.ljust(w) for c, w in zip(row[:-1], widths, strict=True)) + "  " + row[-1])
    print()


def write_json(records: list[dict[str, Any]], path: Path | None) -> None:
    if path is None:
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(records, indent=2) + "\n")
    print(f"wrote {path}")


def figure_dir(out: Path) -> Path:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return out


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
