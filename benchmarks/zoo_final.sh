#!/usr/bin/env bash
# Turn the session's CPU training runs into zoo entries: checkpoints, ONNX, eval metrics, curves, report.
#   bash benchmarks/zoo_final.sh   (GAITSPAN_ASSETS must point at the assets)
set -euo pipefail
cd "$(dirname "$0")/.."
SEED=$(python -c "from gaitspan.assets import find_asset; print(find_asset('seeds/holosoma/fastsac_g1_29dof.onnx'))")
G=zoo/g1_29dof_gaitspan_cpu
S=zoo/g1_23dof_seed_cpu
mkdir -p "$G" "$S"
cp runs/grow_g1_29dof/policy.pt runs/grow_g1_29dof/config.json "$G/"
gaitspan export --policy "$G/policy.pt" --robot g1_29dof --out "$G/policy.onnx"
gaitspan eval --robot g1_29dof --policy "gaitspan=$G/policy.pt" "seed=$SEED" --speeds 0.5 1.0 1.5 2.0 2.2 2.5 \
  --envs 8 --seconds 20 --out "$G/eval" | grep -v "it/s"
gaitspan curve --log-dir runs/grow_g1_29dof --out "$G/curves" \
  --tags episode/tracking_error_xy episode/episode_length_s rollout/episode_return episode/rew_flight_time
cp runs/seed_g1_23dof/seed.pt runs/seed_g1_23dof/seed.onnx runs/seed_g1_23dof/config.json "$S/"
gaitspan eval --robot g1_23dof --policy "seed_g1_23dof=$S/seed.pt" --speeds 0.5 1.0 --envs 8 --seconds 20 \
  --out "$S/eval" | grep -v "it/s"
gaitspan curve --log-dir runs/seed_g1_23dof --out "$S/curves"
rm -f "$G"/curves/*.pdf "$S"/curves/*.pdf
