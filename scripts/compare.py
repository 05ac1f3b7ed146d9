"""OC vs RL comparison: a thin wrapper of :mod:`baselines.compare` (the ``vsa-compare`` command).

``--quick`` runs the benchmark config ``baselines/configs/quick.toml`` through :mod:`baselines.benchmark` (its
report, episodes and figures in ``--out``); without it, the in-process comparison of every env under the full sweeps.

    python scripts/compare.py --quick       # or: python -m scripts.compare --quick, vsa-compare --quick
"""

from __future__ import annotations

from baselines.compare import main

if __name__ == "__main__":
    raise SystemExit(main())
