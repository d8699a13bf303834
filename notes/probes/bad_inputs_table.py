"""Runs representative bad inputs through the `gaitspan` CLI, as a user would, and prints a markdown table:
the command, its exit code, how many lines it printed, the first line, and whether the files it was given are
unchanged (checksums of the case folder before and after).

    OMP_NUM_THREADS=1 nice -n 15 python notes/probes/bad_inputs_table.py [--only SUBSTRING] > table.md

Every case must be refused before any simulation runs: a training case that got through would stop after one
step of two envs (--steps 1 --envs 2), so the table would show it (rc 0) instead of hanging. The wanted row is
rc 2, one line `error: ...`, no traceback, files unchanged. Paths are shown as $TMP (the case folder) and SEED
(the released G1-29 seed, found through GAITSPAN_ASSETS, default /work/shared).
"""
from __future__ import annotations

import argparse
import hashlib
import os
import pickle
import random
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

QUICK = ["--steps", "1", "--envs", "2", "--threads", "1"]  # should a grow case get through, it ends at once


def fixtures(tmp: Path, seed: Path) -> dict[str, Path]:
    """The files and folders the cases use: corrupt, truncated, foreign, a run folder, results, a folder."""
    import torch

    good = tmp / "good.pt"
    torch.save({"kind": "seed", "weights": torch.zeros(4096)}, good)
    made = {"good": good}
    made["truncated"] = tmp / "truncated.pt"
    made["truncated"].write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    rng = random.Random(0)
    made["random"] = tmp / "random.pt"
    made["random"].write_bytes(bytes(rng.randrange(256) for _ in range(3000)))
    made["empty"] = tmp / "empty.pt"
    made["empty"].write_bytes(b"")
    made["pickle"] = tmp / "pickle.pt"
    made["pickle"].write_bytes(pickle.dumps({"a": 1}, protocol=4))
    made["text_onnx"] = tmp / "text.onnx"
    made["text_onnx"].write_text("this is not an ONNX graph\n")
    made["truncated_onnx"] = tmp / "truncated.onnx"
    made["truncated_onnx"].write_bytes(seed.read_bytes()[:20000])
    made["folder"] = tmp / "folder"
    made["folder"].mkdir()
    made["run"] = tmp / "run"  # a folder holding an earlier run
    made["run"].mkdir()
    (made["run"] / "last.pt").write_bytes(b"an earlier run's checkpoint")
    (made["run"] / "compare.json").write_text("{}")
    made["run_policy"] = tmp / "grown"  # a run folder given where its policy.pt is meant
    made["run_policy"].mkdir()
    (made["run_policy"] / "policy.pt").write_bytes(good.read_bytes())
    made["cut_run"] = tmp / "cut_run"  # a run whose checkpoint was cut off
    made["cut_run"].mkdir()
    (made["cut_run"] / "last.pt").write_bytes(made["truncated"].read_bytes())
    made["results"] = tmp / "results"  # an eval folder holding results
    made["results"].mkdir()
    (made["results"] / "metrics.json").write_text("{}")
    return made


def cases(f: dict[str, Path], seed: Path, tmp: Path) -> list[tuple[str, list[str]]]:
    s = str(seed)
    return [
        ("unknown robot", ["eval", "--policy", s, "--robot", "g2_7dof"]),
        ("unknown preset", ["grow", "--preset", "gpu"]),
        ("unknown option", ["grow", "--frobnicate", "3"]),
        ("misspelled option", ["eval", "--policy", s, "--speed", "0.5"]),
        ("no command", []),
        ("not a number", ["eval", "--policy", s, "--envs", "many"]),
        ("speed nan", ["eval", "--policy", s, "--speeds", "nan"]),
        ("speed negative", ["eval", "--policy", s, "--speeds", "0.5", "-1"]),
        ("speed 100 m/s", ["eval", "--policy", s, "--speeds", "100"]),
        ("max speed 100 m/s", ["grow", "--max-speed", "100", *QUICK, "--out", str(tmp / "g")]),
        ("envs 0", ["eval", "--policy", s, "--envs", "0"]),
        ("envs huge", ["eval", "--policy", s, "--envs", "100000"]),
        ("seconds within warm-up", ["eval", "--policy", s, "--seconds", "3"]),
        ("seconds infinite", ["grow", "--seconds", "inf", *QUICK, "--out", str(tmp / "g")]),
        ("unwritable eval out", ["eval", "--policy", s, "--out", "/proc/x"]),
        ("unwritable grow out", ["grow", *QUICK, "--out", "/proc/x"]),
        ("missing policy", ["eval", "--policy", str(tmp / "nope.pt")]),
        ("missing seed policy", ["grow", "--seed-policy", str(tmp / "nope.onnx"), *QUICK, "--out", str(tmp / "g")]),
        ("truncated .pt", ["eval", "--policy", str(f["truncated"])]),
        ("random bytes .pt", ["eval", "--policy", str(f["random"])]),
        ("empty .pt", ["export", "--policy", str(f["empty"]), "--out", str(tmp / "x.onnx")]),
        ("plain pickle .pt", ["eval", "--policy", str(f["pickle"])]),
        ("text named .onnx", ["eval", "--policy", str(f["text_onnx"])]),
        ("truncated .onnx seed", ["grow", "--seed-policy", str(f["truncated_onnx"]), *QUICK, "--out", str(tmp / "g")]),
        ("folder as policy", ["eval", "--policy", str(f["folder"])]),
        ("run folder as policy", ["report", "--policy", str(f["run_policy"])]),
        ("folder as seed policy", ["grow", "--seed-policy", str(f["folder"]), *QUICK, "--out", str(tmp / "g")]),
        ("file as log folder", ["curve", "--log-dir", str(f["good"])]),
        ("resume without checkpoint", ["grow", "--resume", *QUICK, "--out", str(tmp / "typo")]),
        ("resume a cut-off checkpoint", ["grow", "--resume", *QUICK, "--out", str(f["cut_run"])]),
        ("existing run, grow", ["grow", *QUICK, "--out", str(f["run"])]),
        ("existing run, train-seed", ["train-seed", *QUICK, "--out", str(f["run"])]),
        ("existing run, compare", ["compare", "--steps", "1", "--out", str(f["run"])]),
        ("existing results, eval", ["eval", "--policy", s, "--out", str(f["results"])]),
        ("robot without a seed", ["grow", "--robot", "k1_22dof", *QUICK, "--out", str(tmp / "k1")]),
        ("warp without MuJoCo Warp", ["grow", "--backend", "warp", *QUICK, "--out", str(tmp / "w")]),
        ("unknown terrain", ["report", "--policy", s, "--terrains", "lava:3"]),
        ("unknown simulation", ["report", "--policy", s, "--sim2sim", "bullet"]),
        ("bad speed ramp", ["play", "--policy", s, "--speed-ramp", "0:fast"]),
        ("train-seed without budget", ["train-seed", "--seconds", "None", "--steps", "None", "--out", str(tmp / "t")]),
    ]


def tree_digest(root: Path) -> str:
    """Checksum of every path and file under ``root`` (a refused command must leave them as they were)."""
    h = hashlib.sha256()
    for path in sorted(root.rglob("*")):
        h.update(str(path.relative_to(root)).encode())
        if path.is_file():
            h.update(hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--only", default="", help="run the cases whose name contains this")
    args = p.parse_args()
    assets = Path(os.environ.get("GAITSPAN_ASSETS", "/work/shared"))
    seed = assets / "seeds" / "holosoma" / "fastsac_g1_29dof.onnx"
    env = {**os.environ, "GAITSPAN_ASSETS": str(assets), "OMP_NUM_THREADS": "1"}
    rows, good = [], 0
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        files = fixtures(tmp, seed)
        work = tmp / "cwd"  # where each command runs: nothing may appear there either (MUJOCO_LOG.TXT, out/)
        work.mkdir()
        todo = [c for c in cases(files, seed, tmp) if args.only in c[0]]
        for label, argv in todo:
            before = tree_digest(tmp)
            start = time.perf_counter()
            done = subprocess.run([sys.executable, "-m", "gaitspan", *argv], cwd=work, env=env, capture_output=True,
                                  text=True, timeout=300)
            seconds = time.perf_counter() - start
            unchanged = tree_digest(tmp) == before
            err = [line for line in done.stderr.splitlines() if line.strip()]
            out = [line for line in done.stdout.splitlines() if line.strip()]
            first = (err or out or [""])[0]
            ok = done.returncode == 2 and len(err) == 1 and first.startswith("error: ") and unchanged \
                and "Traceback" not in done.stderr
            good += ok
            shown = " ".join(shlex.quote(a) for a in argv).replace(str(seed), "SEED").replace(str(tmp), "$TMP")
            first = first.replace(str(seed), "SEED").replace(str(tmp), "$TMP").replace("|", "\\|")
            rows.append(f"| {label} | `gaitspan {shown}` | {done.returncode} | {len(err) + len(out)} | {first} | "
                        f"{'yes' if unchanged else 'NO'} | {seconds:.1f} |")
    print("| case | command | rc | lines | first line | files unchanged | s |")
    print("|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    print(f"\n{good} of {len(rows)} cases end with rc 2, one `error:` line, no traceback and their files unchanged.")
    return 0 if good == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
