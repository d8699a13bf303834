#!/bin/bash
# Check a running train-seed run without stopping it: copy its checkpoint, export the copy at the checkpoint's
# time (a --resume with --seconds = that time trains nothing), then the 32-env eval.
#   GAITSPAN_ASSETS=... notes/probes/seed_check_copy.sh ROBOT RUN_DIR [ALGO]
set -e
robot=$1; run=$2; algo=${3:-fastsac}; tmp=$(mktemp -d)
cp "$run"/{last.pt,config.json} "$tmp"/; [ -f "$run/replay.pt" ] && cp "$run/replay.pt" "$tmp"/
t=$(python -c "import torch; print(int(torch.load('$tmp/last.pt', weights_only=False, map_location='cpu')['wall_seconds']))")
echo "checkpoint at ${t} s"
gaitspan train-seed --robot "$robot" --algo "$algo" --seconds "$t" --threads 1 --torch-threads 1 --no-progress \
    --resume --out "$tmp" | tail -1
gaitspan eval --robot "$robot" --policy seed="$tmp/seed.onnx" --speeds 0.0 0.5 1.0 --envs 32 --seconds 20 \
    --threads 1 --torch-threads 1 --no-progress --out "$tmp/eval" | tail -6
