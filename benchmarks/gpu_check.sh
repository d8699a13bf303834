#!/usr/bin/env bash
# GPU check on a machine with a CUDA GPU and torch but no MuJoCo and no network.
#
#   bash benchmarks/gpu_check.sh WHEEL_DIR [OUT_DIR] [-- extra gpu_check.py arguments]
#
# WHEEL_DIR holds the wheels for mujoco, mujoco-warp, warp-lang and their dependencies (mujoco-core,
# absl-py, etils, ...); a wheel too big to carry whole may come split as NAME.whl.part00, .part01, ...
# which are joined (in version-sort order of the suffix) into /tmp first. Installs them offline with
# pip (torch is left as it is), then runs benchmarks/gpu_check.py. Robot models: $GAITSPAN_ASSETS, or
# ./shared when the repository copy has one. Results: OUT_DIR (default $OUT, else out/gpu_check).
set -euo pipefail

wheel_dir=${1:?usage: gpu_check.sh WHEEL_DIR [OUT_DIR] [-- gpu_check.py args]}
shift
out_dir=${OUT:-out/gpu_check}
if [[ $# -gt 0 && $1 != "--" ]]; then out_dir=$1; shift; fi
[[ ${1:-} == "--" ]] && shift
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
mkdir -p "$out_dir"
out_dir=$(cd "$out_dir" && pwd)
python=${PYTHON:-python3}

# 1. wheels: whole ones as they are, split ones joined
wheels=$(mktemp -d /tmp/gpu_check_wheels.XXXXXX)
trap 'rm -rf "$wheels"' EXIT
shopt -s nullglob
for whl in "$wheel_dir"/*.whl; do cp "$whl" "$wheels/"; done
declare -A joined=()
for part in "$wheel_dir"/*.whl.part*; do
  base=$(basename "${part%.part*}")
  [[ -n ${joined[$base]:-} ]] && continue
  joined[$base]=1
  printf '%s\n' "$wheel_dir/$base".part* | sort -V | xargs cat > "$wheels/$base"
  echo "[gpu_check.sh] joined $base ($(du -h "$wheels/$base" | cut -f1))"
done
ls -l "$wheels"

# 2. offline install; torch must stay the machine's CUDA build
torch_before=$("$python" -c "import torch; print(torch.__version__)")
# by name: pip takes the wheels that fit this Python and platform, and their dependencies, from the folder
"$python" -m pip install --no-index --find-links "$wheels" mujoco mujoco-warp warp-lang 2>&1 | tail -n 5
torch_after=$("$python" -c "import torch; print(torch.__version__)")
if [[ $torch_before != "$torch_after" ]]; then
  echo "[gpu_check.sh] torch changed from $torch_before to $torch_after" >&2
  exit 1
fi
"$python" -m pip freeze > "$out_dir/pip_freeze.txt"
nvidia-smi > "$out_dir/nvidia_smi.txt" 2>&1 || true

# 3. the package from this checkout (no install: its dependencies are the ones above), the assets
export PYTHONPATH="$repo/src${PYTHONPATH:+:$PYTHONPATH}"
if [[ -z ${GAITSPAN_ASSETS:-} && -d "$repo/shared/robots" ]]; then export GAITSPAN_ASSETS="$repo/shared"; fi
if [[ -z ${GAITSPAN_ASSETS:-} ]]; then
  echo "[gpu_check.sh] set GAITSPAN_ASSETS to the folder holding robots/ (or put it at ./shared)" >&2
  exit 1
fi
"$python" -c "import mujoco, warp, mujoco_warp, torch
print('mujoco', mujoco.__version__, 'warp', warp.__version__, 'mujoco_warp', mujoco_warp.__version__)
print('torch', torch.__version__, 'cuda', torch.cuda.is_available())"

# 4. measure
cd "$repo"
"$python" benchmarks/gpu_check.py --out "$out_dir" "$@" 2>&1 | tee "$out_dir/gpu_check.log"
