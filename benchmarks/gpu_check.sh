#!/usr/bin/env bash
# CUDA check of jpseg on a machine with nothing prepared but the checkout (<= 5 min on one GPU):
#   1. install (a venv in .venv-gpu with pip install -e ".[test]"; JPSEG_PYTHON=path/to/python
#      uses an existing environment instead),
#   2. the CUDA-marked tests (pytest -m cuda),
#   3. STEPS training steps of the paper preset (full ablation, batch 6, on 3 generated rooms with
#      the bundled 2D network's features from 10 views at 160x120), float32 and --bf16, with s/step,
#   4. predict on a generated room on CUDA and on the CPU, with the share of vertices whose labels
#      agree, and the timings of every part.
# Without CUDA it runs the same on the CPU (JPSEG_GPU_CHECK_STEPS=3 keeps it short there).
#   bash benchmarks/gpu_check.sh                      # STEPS=50 on CUDA
#   JPSEG_GPU_CHECK_STEPS=3 JPSEG_PYTHON=.venv/bin/python bash benchmarks/gpu_check.sh
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
WORK=$(mktemp -d "${TMPDIR:-/tmp}/jpseg-gpu-check.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
t0=$SECONDS
lap() { echo "[$(( SECONDS - t0 )) s] $*"; }

if [ -n "${JPSEG_PYTHON:-}" ]; then
  PY=$JPSEG_PYTHON
else
  if [ ! -x .venv-gpu/bin/python ]; then
    python3 -m venv .venv-gpu
    .venv-gpu/bin/pip install -q -e ".[test]"
  fi
  PY=.venv-gpu/bin/python
fi
export PYTHONPATH=$ROOT
DEVICE=$("$PY" -c "import torch; print('cuda' if torch.cuda.is_available() else 'cpu')")
STEPS=${JPSEG_GPU_CHECK_STEPS:-50}
lap "installed; device $DEVICE"
"$PY" -c "import torch, jpseg; print('torch', torch.__version__, 'jpseg', jpseg.__file__); \
print(torch.cuda.get_device_name(0) if torch.cuda.is_available() else 'no CUDA: CPU fallback')"

lap "CUDA-marked tests"
"$PY" -m pytest -q -m cuda tests/test_cuda.py -p no:cacheprovider

lap "generating 3 rooms, their views and features"
"$PY" -m jpseg synth "$WORK/data" --scenes 3 --seed 0 --val 0 --test 0 --quiet
"$PY" -m jpseg render --data-root "$WORK/data" --split train --out "$WORK/out" --view-size 160x120 \
  --max-views 10 --quiet
"$PY" -m jpseg backproject --data-root "$WORK/data" --split train --out "$WORK/out" --device "$DEVICE" --quiet
for bf in "" "--bf16"; do
  lap "train points --preset paper, $STEPS steps ${bf:-float32}"
  "$PY" benchmarks/train_speed.py --child points --preset paper --steps "$STEPS" --data "$WORK/data" \
    --device "$DEVICE" --threads "$(nproc)" --no-parts $bf |
    "$PY" -c "import json, sys; r = json.loads(sys.stdin.read().splitlines()[-1]); \
print(f\"  {r['step_s']:.3f} s/step, {1 / r['step_s']:.2f} steps/s, {r['gflops']:.0f} GFLOP/s, \
peak host memory {r['peak_mb']:.0f} MB, loss {r['losses'][0]:.3f} -> {r['losses'][-1]:.3f}\")"
done

ROOM="$WORK/data/scans/scene1000_00"
for dev in "$DEVICE" cpu; do
  lap "predict on $dev"
  "$PY" -m jpseg predict "$ROOM" --out "$WORK/out-$dev" --device "$dev" --quiet
done
"$PY" - "$WORK" "$DEVICE" <<'PY'
import sys
from pathlib import Path

import numpy as np

work, dev = Path(sys.argv[1]), sys.argv[2]
a = np.loadtxt(next((work / f"out-{dev}" / "predictions").glob("*.txt")), dtype=np.int64)
b = np.loadtxt(next((work / "out-cpu" / "predictions").glob("*.txt")), dtype=np.int64)
print(f"  predict labels {dev} vs cpu: {len(a)} vertices, agreement {np.mean(a == b):.4%}")
PY
lap "done"
