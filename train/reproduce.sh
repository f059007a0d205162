#!/usr/bin/env bash
# Reproduce train/results/ with train/sweep.py: PPO through 4 servos x 3 seeds and PPO-Lagrangian
# (train/ppo_lagrangian.py) through PID at cost limits 0 and 5 and through VB-PSMC at 0, x 3
# seeds, 300k steps each, two runs at a time on 2 cores (one core each); every run's final
# evaluation (100 episodes with the training servo) and train-with x deploy-with matrix (20
# episodes per cell and seed, faults none and medium, deployed also through the baselines
# pid_sat, slew_pid, cascade and otg_pid); the summary with the cost while learning; then PPO
# on Reacher-v5 with and without the servo (train/reacher.py, about 9 minutes more).
# Usage: bash train/reproduce.sh [RUNS_DIR] [sweep options, e.g. --backend ray --ray-address HEAD]
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
RUNS=${1:-runs}
shift || true
export MUJOCO_GL=egl
$PY train/sweep.py --servos pid psmc vbpsmc vbpsmc_strict --seeds 0 1 2 \
  --lagrangian pid:0 pid:5 vbpsmc:0 --out "$RUNS" --results train/results "$@"
# PPO on Reacher-v5 through VB-PSMC (VBPSMCReacher-v0) and without it, 3 seeds each:
# train/results/reacher.{csv,md}.
$PY train/reacher.py --seeds 0 1 2 --out "$RUNS" > /dev/null
