#!/usr/bin/env bash
# Retrain the default RL models (training seed 0) of PPO and SAC on five envs, the pendulums and the three
# brachiators: 10 models, baselines/models/<EnvName>_<algo>.zip + manifest, with the budgets of
# baselines/hyperparams.py. About 20 minutes on 2 CPU cores for the pendulums (SAC ~75 steps/s, PPO ~3000
# steps/s), about 90 more for the three brachiators (PPO ~300-600 steps/s: a brachiation step is slower).
# Not here: the hopper's models and the per-seed models of baselines/models/seeds/ (their commands are in
# baselines/models/manifest.md).
# Usage: bash scripts/train_all.sh [extra args for baselines.train, e.g. --no-progress]
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-.venv/bin/python}"
for env in vsa_envs/PendulumTrack-v0 vsa_envs/PendulumVSA-v0 \
  vsa_envs/Brachiation-v0 vsa_envs/BrachiationSwingUp-v0 vsa_envs/BrachiationVSA-v0; do
  for algo in ppo sac; do
    # a config that trains with SBX (baselines.hyperparams' impl) goes through baselines.long_run, not baselines.train
    if ! "$PY" -c "import sys; from baselines.hyperparams import config_for; sys.exit(config_for('$env', '$algo').impl != 'sb3')"; then
      echo "skipping $env $algo: its config trains with SBX (baselines.long_run; manifest.md has the commands)" >&2
      continue
    fi
    "$PY" -m baselines.train --env "$env" --algo "$algo" --seed 0 --out baselines/models "$@"
  done
done
