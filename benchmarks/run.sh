#!/usr/bin/env bash
# The CPU benchmarks, kept out of the test suite (minutes, and noisy on shared machines).
#
#   GAITSPAN_ASSETS=../shared bash benchmarks/run.sh [OUT_DIR]     (default: out/benchmarks)
#
# Each figure is printed next to its baseline measured in the same run; JSON copies go to OUT_DIR.
# Run on an otherwise idle machine: another busy process changes every ratio.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-out/benchmarks}
mkdir -p "$out"
seed=$(python -c "from gaitspan.assets import find_asset; print(find_asset('seeds/holosoma/fastsac_g1_29dof.onnx'))")

echo "== env throughput, g1_29dof, 256 envs, 2 threads, randomisation on, zero actions"
python benchmarks/env_throughput.py --robot g1_29dof --envs 256 --threads 2 --json "$out/env_throughput_zero.json"
echo "== env throughput, the same driven by the released G1 seed"
python benchmarks/env_throughput.py --robot g1_29dof --envs 256 --threads 2 --policy "$seed" \
  --json "$out/env_throughput_seed.json"
echo "== training throughput, g1_23dof seed training, cpu preset, 128 envs"
python benchmarks/train_throughput.py --env g1_23dof --preset cpu --num-envs 128 --steps 60 --threads 1 \
  | tee "$out/train_throughput_g1_23dof.txt"
