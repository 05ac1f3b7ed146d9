#!/usr/bin/env bash
# Retrain every shipped RL baseline (baselines/models/*.zip + manifest) with the budgets of
# baselines/hyperparams.py. About 20 minutes on 2 CPU cores (SAC ~75 steps/s, PPO ~3000 steps/s).
# Usage: bash scripts/train_all.sh [extra args for baselines.train, e.g. --no-progress]
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-.venv/bin/python}"
for env in vsa_envs/PendulumTrack-v0 vsa_envs/PendulumVSA-v0; do
  for algo in ppo sac; do
    "$PY" -m baselines.train --env "$env" --algo "$algo" --seed 0 --out baselines/models "$@"
  done
done
