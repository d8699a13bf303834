"""Run folders: refused reuse, --resume without a checkpoint, a second process, unwritable folders."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys

import pytest

from gaitspan.errors import GaitSpanError
from gaitspan.run_folder import (
    LOCK_NAME,
    RunFolderError,
    claimed_run_folder,
    discarded_when_refused,
    ensure_writable,
)


def _checksums(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_new_folder_is_claimed_and_released(tmp_path):
    out = tmp_path / "run"
    with claimed_run_folder(out, resume=False, overwrite=False):
        assert (out / LOCK_NAME).read_text().strip() == str(os.getpid())
    assert out.is_dir() and not (out / LOCK_NAME).exists()


def test_an_existing_run_is_refused_and_left_as_it_was(tmp_path):
    (tmp_path / "last.pt").write_bytes(b"checkpoint")
    (tmp_path / "policy.pt").write_bytes(b"policy")
    before = _checksums(tmp_path)
    with pytest.raises(RunFolderError, match=r"already holds a run \(last.pt\): pass --resume .* --overwrite"):
        with claimed_run_folder(tmp_path, resume=False, overwrite=False):
            pytest.fail("the run must not start")
    assert _checksums(tmp_path) == before


def test_overwrite_deletes_the_old_run_and_resume_keeps_it(tmp_path):
    (tmp_path / "last.pt").write_bytes(b"checkpoint")
    (tmp_path / "snapshots").mkdir()
    (tmp_path / "snapshots" / "step_1.pt").write_bytes(b"x")
    with claimed_run_folder(tmp_path, resume=True, overwrite=False):
        assert (tmp_path / "last.pt").exists()
    with claimed_run_folder(tmp_path, resume=False, overwrite=True):
        assert sorted(p.name for p in tmp_path.iterdir()) == [LOCK_NAME]
    with pytest.raises(RunFolderError, match="pass one of them"):
        with claimed_run_folder(tmp_path, resume=True, overwrite=True):
            pass


def test_resume_without_a_checkpoint_is_an_error(tmp_path):
    for folder in (tmp_path / "typo", tmp_path):
        with pytest.raises(RunFolderError, match="holds no checkpoint"):
            with claimed_run_folder(folder, resume=True, overwrite=False):
                pass
    assert not (tmp_path / "typo").exists()


def test_a_second_process_on_the_folder_is_refused_and_a_stale_lock_taken_over(tmp_path):
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / LOCK_NAME).write_text(f"{sleeper.pid}\n")
        with pytest.raises(RunFolderError, match=f"another gaitspan process \\(pid {sleeper.pid}\\)"):
            with claimed_run_folder(tmp_path, resume=False, overwrite=False):
                pass
    finally:
        sleeper.kill()
        sleeper.wait()
    with claimed_run_folder(tmp_path, resume=False, overwrite=False):  # its process is gone: stale
        assert (tmp_path / LOCK_NAME).read_text().strip() == str(os.getpid())


@pytest.mark.skipif(sys.platform != "linux", reason="needs /proc")
def test_an_unwritable_folder_is_one_clear_error():
    with pytest.raises(RunFolderError, match=r"cannot write to /proc/x"):
        ensure_writable("/proc/x")
    with pytest.raises(RunFolderError, match=r"cannot write to /proc/x"):
        with claimed_run_folder("/proc/x", resume=False, overwrite=False):
            pass


def test_a_refused_command_takes_back_the_folders_it_made(tmp_path):
    """Bad input found after the folder was made (a seed that does not load) removes the new folders, parents
    included; a folder holding a file the command did not spare, an older folder, or another error keeps them."""
    out = tmp_path / "new" / "run"
    with pytest.raises(GaitSpanError):
        with discarded_when_refused(out), claimed_run_folder(out, resume=False, overwrite=False):
            assert (out / LOCK_NAME).exists()
            raise GaitSpanError("the seed does not load")
    assert sorted(tmp_path.iterdir()) == []
    with pytest.raises(GaitSpanError):  # a report's extracted seed is spared, so its folder still goes
        with discarded_when_refused(out, spare=("*seed.onnx",)):
            ensure_writable(out)
            (out / "seed.onnx").write_bytes(b"x")
            raise GaitSpanError("refused")
    assert sorted(tmp_path.iterdir()) == []
    with pytest.raises(GaitSpanError):  # a file written by the run keeps the folder (and so its parent)
        with discarded_when_refused(out):
            ensure_writable(out)
            (out / "last.pt").write_bytes(b"work")
            raise GaitSpanError("late")
    assert (out / "last.pt").exists()
    older = tmp_path / "older"
    older.mkdir()
    with pytest.raises(GaitSpanError):  # a folder that was there before is never removed
        with discarded_when_refused(older):
            raise GaitSpanError("refused")
    assert older.is_dir()
    with pytest.raises(KeyboardInterrupt):  # Ctrl-C keeps what exists
        with discarded_when_refused(tmp_path / "kept"):
            ensure_writable(tmp_path / "kept")
            raise KeyboardInterrupt
    assert (tmp_path / "kept").is_dir()


def test_resume_under_other_options_is_refused_naming_them_and_the_runs_command(tmp_path, capsys):
    import dataclasses
    import json

    from gaitspan.cli import main
    from gaitspan.config.grow import Grow

    saved = dataclasses.asdict(Grow(out=tmp_path).resolved())
    saved["rewards"]["hslip_comp_share"] = 0.5
    config = {"command": f"gaitspan grow --hslip-comp-share 0.5 --out {tmp_path}", "grow": saved}
    (tmp_path / "config.json").write_text(json.dumps(config, default=str))
    (tmp_path / "last.pt").write_bytes(b"checkpoint")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert main(["grow", "--resume", "--seconds", "60", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "rewards.hslip-comp-share was 0.5, now 1.0" in err and "add --hslip-comp-share 0.5" in err
    assert f"gaitspan grow --hslip-comp-share 0.5 --out {tmp_path}" in err and "--overwrite" in err
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before  # nothing touched, no lock left


def test_changed_options_ignore_the_budget_and_threads_and_read_old_folders_by_their_old_values():
    from gaitspan.run_folder import changed_options

    saved = {"seed": 0, "seconds": 14400.0, "env": {"threads": 1, "robot": "t1_29dof"},
             "rewards": {"tracking_sigma_speed_ref": 1.0}}  # written before the H-SLIP options existed
    now = {"seed": 0, "seconds": 28800.0, "env": {"threads": 2, "robot": "t1_29dof"},
           "rewards": {"tracking_sigma_speed_ref": 1.0, "hslip_stance_after_flight": False, "hslip_comp_share": 1.0,
                       "an_option_added_later": 3}}
    assert changed_options(saved, now) == []  # a longer budget, more threads, options at their old values
    now["rewards"]["hslip_stance_after_flight"] = True  # e.g. a preset whose default changed since
    now["seed"] = 1
    assert changed_options(saved, now) == [("seed", 0, 1), ("rewards.hslip_stance_after_flight", False, True)]


def test_the_refusal_names_the_flags_that_restore_each_option():
    from gaitspan.run_folder import _flag

    assert _flag("rewards.hslip_stance_after_flight", False) == "--no-hslip-stance-after-flight"
    assert _flag("env.randomization", True) == "--randomization"
    assert _flag("ppo.symmetry_augmentation", False) == "--ppo.no-symmetry-augmentation"
    assert _flag("anchor.disabled", ["sa_temporal"]) == "--anchor.disabled sa_temporal"
    assert _flag("seed", 3) == "--seed 3" and _flag("actor.residual_range", 0.5) == "--residual-range 0.5"
