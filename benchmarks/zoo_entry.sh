#!/usr/bin/env bash
# Make the zoo's grown G1-29 entry from one training snapshot (the best one on the learning-speed eval):
#   bash benchmarks/zoo_entry.sh RUN_DIR SNAPSHOT.pt [OUT_DIR]   (GAITSPAN_ASSETS must point at the assets)
# Writes OUT_DIR (default zoo/g1_29dof_gaitspan_cpu): policy.pt, policy.onnx, config.json, train.json,
# eval/ (issue 11's check: 0.5-2.5 m/s, 8 envs, 20 s, randomisation on, grown vs seed) and curves/.
set -euo pipefail
cd "$(dirname "$0")/.."
RUN=$1
SNAP=$2
G=${3:-zoo/g1_29dof_gaitspan_cpu}
SEED=$(python -c "from gaitspan.assets import find_asset; print(find_asset('seeds/holosoma/fastsac_g1_29dof.onnx'))")
rm -rf "$G" && mkdir -p "$G"
python - "$RUN" "$SNAP" "$G" <<'PY'
import json, platform, sys
from pathlib import Path
import torch
from gaitspan.safe_io import check_plain
from gaitspan.train.snapshots import read_snapshot
run, snap, out = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
payload = read_snapshot(snap)
train = payload.pop("train")
check_plain(payload, "policy"); torch.save(payload, out / "policy.pt")
config = json.loads((run / "config.json").read_text())
(out / "config.json").write_text(json.dumps(config, indent=2) + "\n")
machine = f"{platform.machine()}, {__import__('os').cpu_count()} CPU cores, no GPU"
info = {"wall_clock_s": round(train["wall_clock_s"], 1), "env_steps": train["env_steps"], "algo": train["algo"],
        "preset": config["grow"]["preset"], "machine": machine, "snapshot": snap.name, "run": run.name}
(out / "train.json").write_text(json.dumps(info, indent=2) + "\n")
print(json.dumps(info))
PY
gaitspan export --policy "$G/policy.pt" --robot g1_29dof --out "$G/policy.onnx"
gaitspan eval --robot g1_29dof --policy "grown=$G/policy.pt" "seed=$SEED" --speeds 0.5 1.0 1.5 2.0 2.2 2.5 \
  --envs 8 --seconds 20 --threads 1 --out "$G/eval" | grep -v "it/s"
gaitspan curve --log-dir "$RUN" --out "$G/curves" \
  --tags episode/tracking_error_xy episode/episode_length_s rollout/episode_return episode/rew_flight_time
rm -f "$G"/curves/*.pdf
