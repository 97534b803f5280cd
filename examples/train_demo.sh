#!/usr/bin/env bash
# The recipe of jpseg's bundled demo weights (jpseg/data/weights/), from generated v5 rooms, on a CPU.
#
#   bash examples/train_demo.sh [WORK_DIR]        # default: ./demo-train; then copy the two files
#
# Every step is seeded and skips finished work, so an interrupted run continues where it stopped
# (a training resumes from its resume.pt). Each step's wall time goes to WORK_DIR/times.tsv.
# The same jpseg version gives the same rooms and views; the weights match to the last bits only
# on the same machine and thread count (torch's CPU kernels differ elsewhere).
set -euo pipefail
WORK=${1:-demo-train}
mkdir -p "$WORK"
HERE=$(cd "$(dirname "$0")" && pwd)

# step NAME CMD...: run CMD once; a finished step (marker file) is skipped, its time recorded.
step() {
  local name=$1
  shift
  if [ -f "$WORK/steps/$name.done" ]; then
    echo "kept $name"
    return
  fi
  echo "== $name: $*"
  local start=$SECONDS
  "$@"
  mkdir -p "$WORK/steps"
  printf '%s\t%s\n' "$name" "$((SECONDS - start))" >>"$WORK/times.tsv"
  touch "$WORK/steps/$name.done"
}

# train RUN_DIR ARGS...: start the run, or resume it where it was interrupted.
train() {
  local run=$1
  shift
  if [ -f "$run/resume.pt" ]; then
    jpseg train "$@" --run "$run" --resume --quiet
  else
    jpseg train "$@" --run "$run" --quiet
  fi
}

# 1. The 2D network on its own 60 rooms (48 train, 12 val), so that the point network's training
#    rooms get features from a network that never saw them: 60 synthetic views a room at 320x240,
#    the small encoder at 160x120, class-weighted loss, 12 epochs.
IMG=$WORK/image
step image-synth jpseg synth "$IMG/data" --scenes 60 --seed 11 --val 0.2 --test 0 --quiet
for split in train val; do
  step "image-render-$split" jpseg render --data-root "$IMG/data" --split "$split" --out "$IMG/out" \
    --view-size 320x240 --max-views 60 --quiet
done
step image-train train "$IMG/run" image --data-root "$IMG/data" --out "$IMG/out" --image-size 160x120 \
  --batch-size 8 --epochs 12 --class-weighted --val-stride 3 --seed 0

# 2. The joint point network on 190 other rooms: 150 train, 10 val (checkpoint selection) and 30
#    test rooms that nothing looks at before step 3. 40 views a room at 320x240 (what predict
#    renders for these weights), the lite preset with all inputs, 3000 steps, poly learning rate.
PTS=$WORK/points
step points-synth jpseg synth "$PTS/data" --scenes 190 --seed 2019 --val 0.053 --test 0.158 --quiet
for split in train val test; do
  step "points-render-$split" jpseg render --data-root "$PTS/data" --split "$split" --out "$PTS/out" \
    --view-size 320x240 --max-views 40 --quiet
  step "points-backproject-$split" jpseg backproject --data-root "$PTS/data" --split "$split" \
    --out "$PTS/out" --weights "$IMG/run/best.safetensors" --labels --quiet
done
step points-train train "$PTS/run" points --data-root "$PTS/data" --out "$PTS/out" --preset lite \
  --ablation full --steps 3000 --lr-schedule poly --val-split val --val-every 1000 --seed 0
# the PointNet++ baseline (xyz only) on the same rooms and steps, for the report
step points-train-xyz train "$PTS/run-xyz" points --data-root "$PTS/data" --out "$PTS/out" --preset lite \
  --ablation xyz --steps 2000 --lr-schedule poly --val-split val --val-every 1000 --seed 0

# 3. The held-out test rooms, once: the joint network, the 2D network alone (from step 2's
#    backproject --labels) and the xyz-only network; the report and the curves.
step test-predict jpseg predict --data-root "$PTS/data" --split test --out "$PTS/out" \
  --weights "$PTS/run/best.safetensors" --image-weights "$IMG/run/best.safetensors" --quiet
step test-predict-xyz jpseg predict --data-root "$PTS/data" --split test --out "$PTS/out-xyz" \
  --weights "$PTS/run-xyz/best.safetensors" --quiet
step test-eval python "$HERE/demo_report.py" "$WORK"
echo "weights: $IMG/run/best.safetensors -> jpseg/data/weights/image_demo.safetensors,"
echo "         $PTS/run/best.safetensors -> jpseg/data/weights/points_demo.safetensors"
