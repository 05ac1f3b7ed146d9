"""OC vs RL comparison: a thin wrapper of :mod:`baselines.compare` (the ``vsa-compare`` command).

    python scripts/compare.py --quick       # or: python -m scripts.compare --quick, vsa-compare --quick
"""

from __future__ import annotations

from baselines.compare import main

if __name__ == "__main__":
    raise SystemExit(main())
