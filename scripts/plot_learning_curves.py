"""Learning curves of the RL baselines over training seeds: a figure and a table of the final costs.

    python scripts/plot_learning_curves.py                       # baselines/models/curves/*.csv
    python scripts/plot_learning_curves.py --models outputs/models --out outputs/figures --env vsa_envs/PendulumVSA-v0
    python scripts/plot_learning_curves.py --long-runs baselines/models/long_runs   # + long_runs.png

reads ``<models>/curves/<EnvName>_<algo>_seed<k>.csv`` (written by ``python -m baselines.train --seeds ...``: the
true cost ``J`` of deterministic evaluation episodes during training), writes ``<out>/learning_curves.png`` (one
subplot per env, one line per algo: the mean over seeds, the min..max range shaded; :mod:`baselines.curves`)
and prints, per env and algo, the number of seeds with a curve and the final cost (each seed's last evaluation)
as the mean, min and max over seeds, then the per-seed models that ship without a curve. With ``--long-runs DIR``
it also reads the long runs of :mod:`baselines.long_run` in ``DIR`` (a folder per run), prints each run's last and
best held-out evaluation and writes ``<out>/long_runs.png`` (J, success and the task reached against the steps).
"""

from __future__ import annotations

from pathlib import Path

from baselines.curves import (
    curves_dir,
    final_table,
    plot_learning_curves,
    plot_long_runs,
    read_curves,
    read_long_runs,
    shipped_seeds,
)
from baselines.reporting import figures_or_note, fmt_sig, parser, write_json

EPILOG = ("figures written to --out (default outputs/figures/):\n  learning_curves.png   one subplot per env\n"
          "  long_runs.png         with --long-runs: one row per (env, algo), a line per training seed")


def main(argv: list[str] | None = None) -> int:
    p = parser(__doc__.splitlines()[0], epilog=EPILOG, out_default="outputs/figures",
               fast_help="accepted for uniformity (nothing to compute)")  # fmt: skip
    p.add_argument("--models", type=Path, default=Path("baselines/models"),
                   help="models folder holding curves/ (or the curves folder itself)")  # fmt: skip
    p.add_argument("--env", nargs="+", default=None, metavar="ID", help="only these env ids (default: all found)")
    p.add_argument("--algo", nargs="+", default=None, metavar="ALGO", help="only these algos (default: all found)")
    p.add_argument("--long-runs", type=Path, default=None, metavar="DIR",
                   help="also the long runs in DIR (baselines.long_run's folders, e.g. baselines/models/long_runs)")
    args = p.parse_args(argv)
    if args.long_runs is not None:
        _long_runs(args)
    curves = read_curves(args.models, args.env, args.algo)
    if not curves:
        print(f"no learning curves (<EnvName>_<algo>_seed<k>.csv) in {curves_dir(args.models)}; "
              "train with: python -m baselines.train --env ID --algo ALGO --seeds 0 1 2 --out DIR")  # fmt: skip
        return 1
    rows = final_table(curves)
    models = shipped_seeds(args.models)
    unlogged = []  # per-seed models that ship without a logged curve
    for r in rows:
        missing = sorted(set(models.get((r["env"], r["algo"]), ())) - set(r["seed_ids"]))
        r["seeds_without_curve"] = missing
        unlogged += [f"{r['env']} {r['algo']} seed {k}" for k in missing]
    head = f"{'env':24s} {'algo':5s} {'seeds':>5s} {'steps':>8s} {'final J mean':>13s} {'min':>10s} {'max':>10s}"
    print(f"final eval cost J per (env, algo) over training seeds ({curves_dir(args.models)})")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['env']:24s} {r['algo']:5s} {r['seeds']:5d} {r['timesteps']:8d} {fmt_sig(r['final_J_mean'], 4):>13s} "
              f"{fmt_sig(r['final_J_min'], 4):>10s} {fmt_sig(r['final_J_max'], 4):>10s}")  # fmt: skip
    if unlogged:
        print(f"shipped per-seed models without a logged curve (not in the table): {', '.join(unlogged)}")
    write_json(rows, args.json)
    if not args.no_figures:
        figures_or_note(lambda: [plot_learning_curves(args.models, args.out / "learning_curves.png", curves=curves)])
    return 0


def _long_runs(args) -> None:
    runs = read_long_runs(args.long_runs)
    print(f"long runs in {args.long_runs}: last and best held-out evaluation (best: success first, then J)")
    head = f"{'env':24s} {'algo':5s} {'seed':>4s} {'steps':>10s} {'last J':>10s} {'last ok':>7s} {'best J':>10s} " \
           f"{'best ok':>7s} {'at':>10s}"  # fmt: skip
    print(head)
    print("-" * len(head))
    for (env, alg), rs in runs.items():
        for seed, t, j, ok, _ in rs:
            b = max(range(len(t)), key=lambda i: (ok[i], -j[i]))
            print(f"{env:24s} {alg:5s} {seed:4d} {int(t[-1]):10d} {fmt_sig(j[-1], 4):>10s} {100 * ok[-1]:6.0f}% "
                  f"{fmt_sig(j[b], 4):>10s} {100 * ok[b]:6.0f}% {int(t[b]):10d}")  # fmt: skip
    if runs and not args.no_figures:
        figures_or_note(lambda: [plot_long_runs(args.long_runs, args.out / "long_runs.png", runs=runs)])


if __name__ == "__main__":
    raise SystemExit(main())
