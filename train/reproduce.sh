#!/usr/bin/env bash
# Reproduce train/results/: 4 servos x 3 seeds of PPO and 3 x 3 of PPO-Lagrangian (through PID
# at cost limits 0 and 5, through VB-PSMC at 0; train/ppo_lagrangian.py), 300k steps each, two
# runs at a time on 2 cores; final evaluation (100 episodes with the training servo), the
# train-with x deploy-with matrix (20 episodes per cell and seed, faults none and medium;
# deployed also through the baselines pid_sat, slew_pid, cascade and otg_pid), the summary
# (with the cost while learning), and PPO on Reacher-v5 with and without the servo
# (train/reacher.py, about 9 minutes more). Usage: bash train/reproduce.sh [RUNS_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
RUNS=${1:-runs}
# One thread per run (torch and the vector env), since two runs share the 2 cores.
export OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 MUJOCO_GL=egl
jobs=()
for servo in pid psmc vbpsmc vbpsmc_strict; do
  for seed in 0 1 2; do
    jobs+=("train/ppo.py --servo $servo --seed $seed")
  done
done
for seed in 0 1 2; do
  for lagrangian in "pid 0" "pid 5" "vbpsmc 0"; do
    set -- $lagrangian
    jobs+=("train/ppo_lagrangian.py --servo $1 --cost-limit $2 --seed $seed")
  done
done
printf '%s\n' "${jobs[@]}" | xargs -P 2 -I {} sh -c \
  "$PY {} --out $RUNS --no-progress-bar > /dev/null"
for run in "$RUNS"/VBPSMCArm-v0__*__*; do
  servo=$(basename "$run" | awk -F'__' '{print $2}' | cut -d- -f1)  # vbpsmc-joint: vbpsmc
  $PY train/evaluate.py "$run" --servos "$servo" --faults none --episodes 100 --workers 2 \
    --no-plots --out "$run/eval_final" > /dev/null
  $PY train/evaluate.py "$run" --servos pid psmc vbpsmc pid_sat slew_pid cascade otg_pid \
    --faults none medium --episodes 20 \
    --workers 2 --no-plots --out "$run/eval_matrix" > /dev/null
done
$PY train/summarize.py --runs "$RUNS" --out train/results
# PPO on Reacher-v5 through VB-PSMC (VBPSMCReacher-v0) and without it, 3 seeds each:
# train/results/reacher.{csv,md}.
$PY train/reacher.py --seeds 0 1 2 --out "$RUNS" > /dev/null
