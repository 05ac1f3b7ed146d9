"""The RL baselines' hyperparameters in RL Baselines3 Zoo's YAML format (``baselines/zoo/ppo.yml``, ``sac.yml``).

Usage::

    python -m baselines.zoo [--out DIR] [--check]

writes (default into ``outputs/zoo``; ``--out baselines/zoo`` replaces the shipped files) one file per algorithm
with an entry per registered env id (:func:`baselines.hyperparams.registered_env_ids`), each built by
:func:`zoo_hyperparams` from :func:`baselines.hyperparams.config_for`; ``--check`` writes nothing and exits 1 if
the files in ``--out`` (default: the shipped ``baselines/zoo``) differ from what ``config_for`` gives now (the tests
run it). With the zoo
installed (``pip install -e ".[zoo]"``), from a checkout::

    python -m rl_zoo3.train --algo ppo --env vsa_envs/PendulumVSA-v0 --gym-packages vsa_envs \\
        --conf-file baselines/zoo/ppo.yml --seed 0 --device cpu --num-threads 1 --eval-freq -1

trains the same model as ``python -m baselines.train --env vsa_envs/PendulumVSA-v0 --algo ppo --seed 0``: the
same SB3 keywords, budget (``n_timesteps``), ``n_envs``, network, training wrappers and seeds (checked in
``tests/test_zoo.py``: the zoo's ExperimentManager builds a model whose weights equal ours bit for bit, before
and after a short training on ``PendulumVSA-v0``). ``--seed``, ``--device cpu`` and ``--num-threads 1`` are
what :func:`baselines.train.train` uses; the zoo's defaults are a random seed, ``auto`` (a GPU if there is one)
and torch's thread count.

How the zoo (rl_zoo3 2.9.2) builds the env, and where it differs from :func:`baselines.train.make_train_env`:

* Wrappers. The zoo's ``env_wrapper`` list is applied in order, each around the previous one, *outside* the
  ``Monitor`` that SB3's ``make_vec_env`` puts directly around the registered env (``rl_zoo3.utils.
  get_wrapper_class``; ``ExperimentManager.create_envs`` passes it as ``make_vec_env``'s ``wrapper_class``):
  ``ScaleReward(GripperShaping(PerturbInitialState(Monitor(env))))``. ``make_train_env`` has
  ``ScaleReward(GripperShaping(Monitor(PerturbInitialState(env))))``. Only ``PerturbInitialState`` sits on the
  other side of the ``Monitor``, and it only chooses the ``options["state"]`` of ``reset``, which the ``Monitor``
  passes on unchanged: the starts, the rewards the agent trains on and the logged returns (the env's own,
  unscaled and unshaped, in both) are the same. ``GripperShaping`` is listed only where it is on
  (``gripper_shaping > 0``); ``PerturbInitialState`` and ``ScaleReward`` always are, as in ``make_train_env``.
* Evaluation. The zoo's ``EvalCallback`` (``--eval-freq``, default every 25k steps, ``--eval-episodes`` 5)
  builds its eval env with the same ``env_wrapper`` list (the zoo has no separate eval wrappers), so it
  evaluates from the *training* starts (``init_q_std``, ``init_qdot_std``); SB3's ``evaluate_policy`` reads the
  ``Monitor``'s returns, so the number is the unscaled env return. It is not :func:`baselines.train.
  evaluate_cost`'s ``J`` (the nominal start, then starts of half the training spread, seed 1000): evaluate a
  zoo-trained model with that (``PPO.load(".../vsa_envs-PendulumVSA-v0.zip")``) or ``baselines.compare``.
  ``--eval-freq -1`` turns the zoo's evaluation off.
* Not expressible in the zoo's files: ``baselines.train --vec-env native`` (the package's native vector env;
  the zoo's ``--vec-env`` is ``dummy`` or ``subproc``; ``dummy`` is ``baselines.train``'s default too) and the
  learning-curve log of ``baselines.train --curve-points`` (the zoo's YAML takes a ``callback`` list, which
  would need a callback class with keyword arguments importable from ``baselines.train``).
* Not in the files either: the training env's arguments and the library. The hopper trains on 10-hop episodes
  (``n_hops = 10``; pass ``--env-kwargs n_hops:10`` to ``rl_zoo3.train``), the brachiators' shipped models add a
  capture-radius curriculum (``baselines.long_run``'s stages, ``--env-kwargs capture_radius:0.15`` and so on per
  stage), and where ``impl = "sbx"`` the shipped models trained on SBX (the zoo trains the same config on SB3).
* The zoo makes the env with ``render_mode="rgb_array"`` (no frames are drawn unless asked) and saves under
  ``<log-folder>/<algo>/vsa_envs-<EnvName>_<run>/`` (``/`` becomes ``-``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from baselines.hyperparams import ALGOS, config_for, registered_env_ids

__all__ = ["DEFAULT_OUT", "SHIPPED", "render_zoo_file", "write_zoo_files", "zoo_hyperparams", "main"]

#: the shipped files (what ``--check`` checks by default)
SHIPPED = Path(__file__).resolve().parent / "zoo"
#: where the command writes unless told (not a tracked folder)
DEFAULT_OUT = Path("outputs/zoo")

#: the module that holds the training wrappers, as the zoo's ``env_wrapper`` names them
_WRAPPERS = "baselines.train"


def zoo_hyperparams(env_id: str, algo: str) -> dict[str, Any]:
    """The zoo entry of ``algo`` on ``env_id``: ``n_timesteps``, ``policy``, ``n_envs``, the SB3 keywords of
    :func:`baselines.hyperparams.config_for` (``policy_kwargs`` in the zoo's string form, evaluated by the zoo)
    and the training wrappers as ``env_wrapper``."""
    cfg = config_for(env_id, algo)
    entry: dict[str, Any] = {"n_timesteps": int(cfg.total_timesteps), "policy": "MlpPolicy", "n_envs": int(cfg.n_envs)}
    kw = cfg.sb3_kwargs()
    policy_kwargs = kw.pop("policy_kwargs")
    entry.update(kw)
    entry["policy_kwargs"] = "dict(" + ", ".join(f"{k}={v!r}" for k, v in policy_kwargs.items()) + ")"
    wrappers: list[dict[str, dict[str, float]]] = [
        {f"{_WRAPPERS}.PerturbInitialState": {"q_std": float(cfg.init_q_std), "qdot_std": float(cfg.init_qdot_std)}}
    ]
    if cfg.energy_shaping:
        wrappers.append({f"{_WRAPPERS}.PotentialShaping": {"gamma": float(cfg.gamma),
                                                           "gripper_weight": float(cfg.gripper_shaping),
                                                           "energy_weight": float(cfg.energy_shaping)}})
    elif cfg.gripper_shaping:
        wrappers.append(
            {f"{_WRAPPERS}.GripperShaping": {"weight": float(cfg.gripper_shaping), "gamma": float(cfg.gamma)}}
        )
    wrappers.append({f"{_WRAPPERS}.ScaleReward": {"scale": float(cfg.reward_scale)}})
    entry["env_wrapper"] = wrappers
    return entry


def render_zoo_file(algo: str, env_ids: list[str] | None = None) -> str:
    """The text of ``<algo>.yml``: a header comment, then one entry per env id (default: every registered one)."""
    import yaml

    env_ids = registered_env_ids() if env_ids is None else list(env_ids)
    header = [
        f"# RL Baselines3 Zoo hyperparameters of this repository's {algo.upper()} baselines.",
        "# Generated by `python -m baselines.zoo` from baselines/hyperparams.py (config_for): do not edit,",
        "# regenerate (`python -m baselines.zoo --check` fails while this file is out of date).",
        f"# python -m rl_zoo3.train --algo {algo} --env vsa_envs/PendulumVSA-v0 --gym-packages vsa_envs \\",
        f"#     --conf-file baselines/zoo/{algo}.yml --seed 0 --device cpu --num-threads 1 --eval-freq -1",
        "# (differences from python -m baselines.train: see baselines/zoo.py's docstring)",
    ]
    body = yaml.safe_dump(
        {env_id: zoo_hyperparams(env_id, algo) for env_id in env_ids}, sort_keys=False, default_flow_style=False
    )
    entries = body.replace("\nvsa_envs/", "\n\nvsa_envs/")  # a blank line between entries
    return "\n".join(header) + "\n\n" + entries


def write_zoo_files(out_dir: str | Path = DEFAULT_OUT) -> list[Path]:
    """Write ``<out_dir>/ppo.yml`` and ``<out_dir>/sac.yml``; return their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for algo in sorted(ALGOS):
        path = out_dir / f"{algo}.yml"
        path.write_text(render_zoo_file(algo))
        paths.append(path)
    return paths


def stale_zoo_files(out_dir: str | Path = SHIPPED) -> list[Path]:
    """The files of ``out_dir`` that are missing or differ from :func:`render_zoo_file`'s text."""
    out_dir = Path(out_dir)
    stale = []
    for algo in sorted(ALGOS):
        path = out_dir / f"{algo}.yml"
        if not path.is_file() or path.read_text() != render_zoo_file(algo):
            stale.append(path)
    return stale


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.zoo",
        description="Write the RL baselines' hyperparameters as RL Baselines3 Zoo YAML files (ppo.yml, sac.yml).",
    )
    parser.add_argument("--out", default=None, metavar="DIR",
                        help=f"folder of the YAML files (default {DEFAULT_OUT}; --check: the shipped baselines/zoo; "
                        "--out baselines/zoo replaces the shipped files)")
    parser.add_argument(
        "--check", action="store_true", help="write nothing; exit 1 if the files in --out are not up to date"
    )
    args = parser.parse_args(argv)
    if args.out is None:
        args.out = str(SHIPPED if args.check else DEFAULT_OUT)
    from baselines.reporting import require

    require("yaml", "the zoo files")  # PyYAML: in the rl extra
    if args.check:
        stale = stale_zoo_files(args.out)
        for path in stale:
            print(f"out of date: {path} (regenerate: python -m baselines.zoo --out {args.out})", file=sys.stderr)
        if not stale:
            print(f"up to date: {Path(args.out) / 'ppo.yml'}, {Path(args.out) / 'sac.yml'}")
        return 1 if stale else 0
    for path in write_zoo_files(args.out):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
