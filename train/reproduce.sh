#!/usr/bin/env bash
# Reproduce train/results/: 3 servos x 3 seeds of PPO (300k steps each, two runs at a time on
# 2 cores), final evaluation (100 episodes with the training servo), the train-with x
# deploy-with matrix (20 episodes per cell and seed, faults none and medium; deployed also
# through the baselines pid_sat, slew_pid, cascade and otg_pid), the summary, and PPO on
# Reacher-v5 with and without the servo (train/reacher.py, about 9 minutes more).
# About 20 minutes on an idle 2-core machine. Usage: bash train/reproduce.sh [RUNS_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
RUNS=${1:-runs}
# One thread per run (torch and the vector env), since two runs share the 2 cores.
export OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 MUJOCO_GL=egl
jobs=()
for servo in pid psmc vbpsmc; do
  for seed in 0 1 2; do
    jobs+=("$servo $seed")
  done
done
printf '%s\n' "${jobs[@]}" | xargs -P 2 -L 1 sh -c \
  "$PY train/ppo.py --servo \$0 --seed \$1 --out $RUNS --no-progress-bar > /dev/null"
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
