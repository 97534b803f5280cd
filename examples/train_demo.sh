#!/usr/bin/env bash
# The recipe of jpseg's bundled demo weights (jpseg/data/weights/), from generated scenes, on a CPU.
#
#   bash examples/train_demo.sh [WORK_DIR]        # default: ./demo-train; then copy the two files
#
# Every step is seeded and skips finished work, so an interrupted run continues where it stopped.
# The same jpseg version gives the same scenes and views; the weights match to the last bits only
# on the same machine and thread count (torch's CPU kernels differ elsewhere).
set -euo pipefail
WORK=${1:-demo-train}

# jpseg train RUN_DIR ARGS...: a finished run is kept, an interrupted one resumes.
train() {
  local run=$1
  shift
  if [ -f "$run/summary.json" ]; then
    echo "kept finished run $run"
  elif [ -f "$run/resume.pt" ]; then
    jpseg train "$@" --run "$run" --resume
  else
    jpseg train "$@" --run "$run"
  fi
}

# 1. The 2D network: 60 generated rooms (42 train, 12 val), 60 synthetic views each at 320x240,
#    10 epochs at 160x120 (about 25 min in all on a quiet 2-core machine; one torch thread for
#    training, which is also the faster setting on a busy host).
IMG=$WORK/image
jpseg synth "$IMG/data" --scenes 60 --seed 11
for split in train val; do
  jpseg render --data-root "$IMG/data" --split "$split" --out "$IMG/out" --view-size 320x240 --max-views 60
done
train "$IMG/run" image --data-root "$IMG/data" --out "$IMG/out" --image-size 160x120 \
  --batch-size 8 --epochs 10 --threads 1 --val-stride 3 --seed 0

# 2. The joint point network: 30 other rooms (21 train, 6 val, 3 test), 40 views each at 320x240
#    (predict's defaults), image features from step 1, the lite preset with all inputs, 1500 steps
#    (about 30 min in all).
PTS=$WORK/points
jpseg synth "$PTS/data" --scenes 30 --seed 2019 --train 0.7 --val 0.2 --test 0.1
for split in train val test; do
  jpseg render --data-root "$PTS/data" --split "$split" --out "$PTS/out" --view-size 320x240 --max-views 40
  jpseg backproject --data-root "$PTS/data" --split "$split" --out "$PTS/out" --weights "$IMG/run/best.safetensors"
done
train "$PTS/run" points --data-root "$PTS/data" --out "$PTS/out" \
  --preset lite --ablation full --steps 1500 --val-split val --val-every 500 --seed 0

# 3. Score them on the val rooms with the full pipeline, as the README reports it.
jpseg predict --data-root "$PTS/data" --split val --out "$PTS/out" \
  --weights "$PTS/run/best.safetensors" --image-weights "$IMG/run/best.safetensors"
jpseg eval --split val --data-root "$PTS/data" --out "$PTS/out"
echo "weights: $IMG/run/best.safetensors -> jpseg/data/weights/image_demo.safetensors,"
echo "         $PTS/run/best.safetensors -> jpseg/data/weights/points_demo.safetensors"
