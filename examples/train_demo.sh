#!/usr/bin/env bash
# Reproduces jpseg's bundled demo weights (jpseg/data/weights/) from generated scenes, on a CPU.
#
#   bash examples/train_demo.sh [WORK_DIR]        # default: ./demo-train
#
# Every step is seeded, so the same jpseg version gives the same scenes, views and weights
# (bit-identical on the same machine and thread count; torch's CPU kernels may differ in the last
# bits elsewhere). Each step skips finished work, so an interrupted run continues where it stopped.
set -euo pipefail
WORK=${1:-demo-train}
DATA=$WORK/data
OUT=$WORK/out
VIEWS=(--poses synthetic --width 320 --height 240 --max-views 40)

# 1. 30 generated ScanNet-like rooms: 21 train, 6 val, 3 test.
jpseg synth "$DATA" --scenes 30 --seed 2019 --train 0.7 --val 0.2 --test 0.1

# 2. Synthetic-pose views (greedy coverage order, 40 per scene at 320x240).
for split in train val test; do
  jpseg render --data-root "$DATA" --split "$split" --out "$OUT" "${VIEWS[@]}"
done

# 3. The 2D network on the rendered train views (2D val mIoU after each epoch).
jpseg train image --data-root "$DATA" --out "$OUT" --run "$OUT/runs/image" \
  --image-size 160x120 --epochs 4 --batch-size 8 --seed 0

# 4. Back-project its 256-d features onto every scene's vertices.
for split in train val test; do
  jpseg backproject --data-root "$DATA" --split "$split" --out "$OUT" --weights "$OUT/runs/image/best.safetensors"
done

# 5. The joint point network (lite preset, all inputs: normals, global context, image features).
jpseg train points --data-root "$DATA" --out "$OUT" --run "$OUT/runs/points" \
  --preset lite --ablation full --steps 1200 --val-split val --val-every 400 --seed 0

# 6. Score the result on the val scenes, as the README reports it.
jpseg predict --data-root "$DATA" --split val --out "$OUT" \
  --weights "$OUT/runs/points/best.safetensors" --image-weights "$OUT/runs/image/best.safetensors"
jpseg eval --split val --data-root "$DATA" --out "$OUT"

mkdir -p jpseg/data/weights
cp "$OUT/runs/image/best.safetensors" jpseg/data/weights/image_demo.safetensors
cp "$OUT/runs/points/best.safetensors" jpseg/data/weights/points_demo.safetensors
