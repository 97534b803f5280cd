#!/usr/bin/env bash
# The recipe of jpseg's bundled demo weights (jpseg/data/weights/), from generated rooms, on a CPU.
# It generates version-7 rooms (simulated scans); the bundled weights are its output.
#
#   bash examples/train_demo.sh [WORK_DIR [REAL_DATA]]   # default: ./demo-train; then copy WORK_DIR/ship/*
#
# REAL_DATA (optional): a folder of real ScanNet scenes with ground truth; the real-scan report
# (experiments/real_scans.py) then scores the new weights on them too (WORK_DIR/real/report).
# Every step is seeded and skips finished work, so an interrupted run continues where it stopped
# (a training resumes from its resume.pt). Each step's wall time goes to WORK_DIR/times.tsv. A
# WORK_DIR made by an earlier recipe keeps its finished steps: start a new one to get these weights.
# The same jpseg version gives the same rooms and views; the weights match to the last bits only
# on the same machine and thread count (torch's CPU kernels differ elsewhere).
set -euo pipefail
WORK=${1:-demo-train}
REAL=${2:-}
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
step image-synth jpseg synth "$IMG/data" --scenes 60 --seed 11 --val 0.2 --test 0 --workers 2 --quiet
for split in train val; do
  step "image-render-$split" jpseg render --data-root "$IMG/data" --split "$split" --out "$IMG/out" \
    --view-size 320x240 --max-views 60 --quiet
done
step image-train train "$IMG/run" image --data-root "$IMG/data" --out "$IMG/out" --image-size 160x120 \
  --batch-size 8 --epochs 12 --class-weighted --val-stride 3 --seed 0
IMAGE_WEIGHTS=$IMG/run/best.safetensors

# 2. The point networks on 190 other rooms: 150 train, 10 val (checkpoint selection) and 30 test
#    rooms that nothing looks at before step 4. 40 views a room at 320x240 (what predict renders
#    for these weights). The joint network: the lite preset with all inputs, 6000 steps (its val
#    mIoU still rose from 41 to 51 % over the last 2000), poly learning rate, the image features of
#    half the samples zeroed (--feature-dropout 0.5) so that it labels from geometry where the 2D
#    network is wrong; then three times more steps from the best network so far (--init), each
#    with a new poly schedule from half the learning rate and new samples: 3000 (seed 1, val 51.2
#    -> 54.8 %), 4000 (seed 2, -> 58.8 %), 4000 (seed 3, -> 61.1 % at step 2000, its best);
#    step 3 weighs round 3 against the mean of the last two rounds, then trains a fourth round.
#    Each of rounds 1-3 was kept only if it lifted predict's chosen val pair by a point or more
#    (59.6 -> 66.8 -> 69.3 %). The
#    geometry-only network (xyz, normals, scene encoder; no image features: what labels point
#    clouds, what predict can blend into the joint network's labels, and the report's geometry
#    row): 3000 steps.
PTS=$WORK/points
step points-synth jpseg synth "$PTS/data" --scenes 190 --seed 2019 --val 0.053 --test 0.158 --workers 2 \
  --quiet
for split in train val test; do
  step "points-render-$split" jpseg render --data-root "$PTS/data" --split "$split" --out "$PTS/out" \
    --view-size 320x240 --max-views 40 --quiet
  step "points-backproject-$split" jpseg backproject --data-root "$PTS/data" --split "$split" \
    --out "$PTS/out" --weights "$IMAGE_WEIGHTS" --labels --quiet
done
step points-train train "$PTS/run" points --data-root "$PTS/data" --out "$PTS/out" --preset lite \
  --ablation full --feature-dropout 0.5 --steps 6000 --lr-schedule poly --val-split val --val-every 1000 --seed 0
step points-train-more train "$PTS/run-more" points --data-root "$PTS/data" --out "$PTS/out" --preset lite \
  --ablation full --feature-dropout 0.5 --steps 3000 --lr 5e-4 --lr-schedule poly --val-split val --val-every 1000 \
  --seed 1 --init "$PTS/run/best.safetensors"
step points-train-more-2 train "$PTS/run-more-2" points --data-root "$PTS/data" --out "$PTS/out" --preset lite \
  --ablation full --feature-dropout 0.5 --steps 4000 --lr 5e-4 --lr-schedule poly --val-split val --val-every 1000 \
  --seed 2 --init "$PTS/run-more/best.safetensors"
step points-train-more-3 train "$PTS/run-more-3" points --data-root "$PTS/data" --out "$PTS/out" --preset lite \
  --ablation full --feature-dropout 0.5 --steps 4000 --lr 5e-4 --lr-schedule poly --val-split val --val-every 1000 \
  --seed 3 --init "$PTS/run-more-2/best.safetensors"
ROUND3=$PTS/run-more-3/best.safetensors
step points-train-geometry train "$PTS/run-geometry" points --data-root "$PTS/data" --out "$PTS/out" \
  --preset lite --ablation global --steps 3000 --lr-schedule poly --val-split val --val-every 1000 --seed 0

# 3. predict's defaults for these weights, chosen on the 10 val rooms only (never on the test
#    rooms or a real scan): the share of the geometry-only network's class probabilities blended
#    into the joint network's (0 to 1 in quarters: 0 is the joint network alone, 1 the geometry-only
#    one) and the vote (vertex, or segments: every patch of the mesh's over-segmentation takes its
#    most probable class), by pooled val mIoU (examples/choose_inference.py; WORK/choice.json holds
#    every pair's scores).
step val-predict-joint jpseg predict --data-root "$PTS/data" --split val --out "$PTS/val-joint" \
  --weights "$ROUND3" --image-weights "$IMAGE_WEIGHTS" --vote vertex --save-scores --quiet
step val-predict-geometry jpseg predict --data-root "$PTS/data" --split val --out "$PTS/val-geometry" \
  --weights "$PTS/run-geometry/best.safetensors" --vote vertex --save-scores --quiet
step val-choose python "$HERE/choose_inference.py" "$WORK"
read -r SHARE VOTE < <(python "$HERE/choose_inference.py" "$WORK" --chosen)
echo "chosen on val: geometry share $SHARE, $VOTE vote"
BLEND=()
if [ "$SHARE" != 0 ]; then
  BLEND=(--geometry-weights "$PTS/run-geometry/best.safetensors" --geometry-share "$SHARE")
fi
#    The 10 val rooms picked the checkpoints already, so the next choices are made on rooms of seeds
#    nothing else uses, each by a point or more of pooled mIoU. First on 30 rooms (seed 4343): round 3,
#    or the mean of rounds 2 and 3's last networks with every BatchNorm's statistics estimated again
#    on 900 training windows (jpseg train average: weight averaging over the ends of two
#    learning-rate cycles; 71.1 -> 72.5 %). Then round 4, 4000 more steps from that choice (seed 4),
#    and on 20 rooms of another seed (4646) five candidates: the network chosen first, round 4's
#    best, and the means (BatchNorm estimated again) of rounds 1-3, 3-4 and 2-4's last networks; the
#    best of them if it beats the first by a point there and is no lower than it on 12 rooms of a
#    third seed (4545, a guard; 71.8 -> 76.7 %, guard 68.7 -> 71.3 %: the mean of rounds 3 and 4).
#    Then predict's --rotations for it on the 20 rooms (the scene labelled N times, turned by 360/N
#    degrees more each time, every pass voting): 4 only if they lift the pooled mIoU by a point over
#    1; they make the point network's pass 4 times as long.
#    (One --out a room set: each prediction reuses the views and features and is scored before the next.)
ROOMS=$WORK/choice-rooms
ROOMS2=$WORK/choice-rooms-2
GUARD=$WORK/choice-rooms-3
# (the seed-4343 rooms' step keeps the name it had when they judged the rotations, so that older
#  work folders resume)
step rotations-synth jpseg synth "$ROOMS/data" --scenes 30 --seed 4343 --train 0 --val 1 --test 0 --workers 2 \
  --quiet
# average NAME WEIGHTS...: the mean of the files, BatchNorm estimated again, as run-NAME/best.safetensors
average() {
  local name=$1
  shift
  step "points-$name" jpseg train average "$@" --output "$PTS/run-$name/best.safetensors" \
    --data-root "$PTS/data" --out "$PTS/out" --bn-batches 150 --seed 7 --quiet
}
average average "$PTS/run-more-2/last.safetensors" "$PTS/run-more-3/last.safetensors"
# choose SET NAME WEIGHTS ROTATIONS: predict the room set's rooms, score them into SET/eval-NAME.json
choose() {
  step "choice-predict-$2" jpseg predict --data-root "$1/data" --split val --out "$1/out" \
    --weights "$3" --image-weights "$IMAGE_WEIGHTS" --vote "$VOTE" "${BLEND[@]}" --rotations "$4" --quiet
  step "choice-eval-$2" jpseg eval "$1/out/predictions" --split val --data-root "$1/data" --quiet \
    --output-file "$1/eval-$2.txt"
}
# better MARGIN SET A B...: the B with the highest pooled mIoU when it is MARGIN or more above A's, else A
better() {
  python -c 'import json, sys
s = {n: json.load(open(f"{sys.argv[2]}/eval-{n}.json"))["mean_iou"] for n in sys.argv[3:]}
b = max(sys.argv[4:], key=s.get)
print(b if s[b] - s[sys.argv[3]] >= float(sys.argv[1]) - 1e-9 else sys.argv[3])' "$@"
}
choose "$ROOMS" round3 "$ROUND3" 1
choose "$ROOMS" average "$PTS/run-average/best.safetensors" 1
ONE=$(better 0.01 "$ROOMS" round3 average)  # (a plain assignment: a failed comparison stops the recipe)
ONE_RUN=$([ "$ONE" = average ] && echo points/run-average || echo points/run-more-3)
step points-train-more-4 train "$PTS/run-more-4" points --data-root "$PTS/data" --out "$PTS/out" --preset lite \
  --ablation full --feature-dropout 0.5 --steps 4000 --lr 5e-4 --lr-schedule poly --val-split val --val-every 1000 \
  --seed 4 --init "$WORK/$ONE_RUN/best.safetensors"
average average-123 "$PTS/run-more/last.safetensors" "$PTS/run-more-2/last.safetensors" \
  "$PTS/run-more-3/last.safetensors"
average average-34 "$PTS/run-more-3/last.safetensors" "$PTS/run-more-4/last.safetensors"
average average-234 "$PTS/run-more-2/last.safetensors" "$PTS/run-more-3/last.safetensors" \
  "$PTS/run-more-4/last.safetensors"
step rounds-synth jpseg synth "$ROOMS2/data" --scenes 20 --seed 4646 --train 0 --val 1 --test 0 --workers 2 \
  --quiet
declare -A RUNS=([first]=$ONE_RUN [round4]=points/run-more-4 [average-123]=points/run-average-123
  [average-34]=points/run-average-34 [average-234]=points/run-average-234)
for name in first round4 average-123 average-34 average-234; do
  choose "$ROOMS2" "$name" "$WORK/${RUNS[$name]}/best.safetensors" 1
done
TWO=$(better 0.01 "$ROOMS2" first round4 average-123 average-34 average-234)
if [ "$TWO" != first ]; then
  step guard-synth jpseg synth "$GUARD/data" --scenes 12 --seed 4545 --train 0 --val 1 --test 0 --workers 2 \
    --quiet
  choose "$GUARD" guard-first "$WORK/$ONE_RUN/best.safetensors" 1
  choose "$GUARD" "guard-$TWO" "$WORK/${RUNS[$TWO]}/best.safetensors" 1
  KEPT=$(better 0 "$GUARD" guard-first "guard-$TWO")
  TWO=${KEPT#guard-}
fi
JOINT_RUN=${RUNS[$TWO]}
JOINT=$WORK/$JOINT_RUN/best.safetensors
choose "$ROOMS2" "$TWO-4" "$JOINT" 4
FOUR=$(better 0.01 "$ROOMS2" "$TWO" "$TWO-4")
ROTATIONS=$([ "$FOUR" = "$TWO-4" ] && echo 4 || echo 1)
echo "chosen on the fresh rooms: $JOINT_RUN, $ROTATIONS rotation(s)"

# 4. The held-out test rooms, once, with the chosen share, vote and rotations (what predict does with the
#    shipped weights, which record them as its defaults): the blend, the joint network alone (the
#    same predictions when the chosen share is 0), the 2D network alone (from step 2's backproject
#    --labels) and the geometry-only network. With REAL_DATA, the real-scan report of the same
#    weights; then the report, the curves and the files to ship.
step test-predict jpseg predict --data-root "$PTS/data" --split test --out "$PTS/out" \
  --weights "$JOINT" --image-weights "$IMAGE_WEIGHTS" --vote "$VOTE" "${BLEND[@]}" --rotations "$ROTATIONS" \
  --quiet
if [ "$SHARE" = 0 ]; then  # (no blend: predict's defaults are the joint network alone)
  ln -sfnT out "$PTS/out-joint"
else
  step test-predict-joint-alone jpseg predict --data-root "$PTS/data" --split test --out "$PTS/out-joint" \
    --weights "$JOINT" --image-weights "$IMAGE_WEIGHTS" --vote "$VOTE" --rotations "$ROTATIONS" --quiet
fi
step test-predict-geometry jpseg predict --data-root "$PTS/data" --split test --out "$PTS/out-geometry" \
  --weights "$PTS/run-geometry/best.safetensors" --vote "$VOTE" --quiet
REPORT_ARGS=(--vote "$VOTE" --geometry-share "$SHARE" --rotations "$ROTATIONS")
if [ -n "$REAL" ]; then
  step real-report python "$HERE/../experiments/real_scans.py" "$REAL" --work "$WORK/real" \
    --weights "$JOINT" --image-weights "$IMAGE_WEIGHTS" \
    --geometry-weights "$PTS/run-geometry/best.safetensors" --geometry-share "$SHARE" --vote "$VOTE" \
    --rotations "$ROTATIONS"
  REPORT_ARGS+=(--real "$WORK/real/report/report.json")
fi
step test-eval python "$HERE/demo_report.py" "$WORK" "${REPORT_ARGS[@]}" --joint-run "$JOINT_RUN"
echo "weights to bundle: $WORK/ship/{image_demo,points_demo,points_geometry}.safetensors -> jpseg/data/weights/"
