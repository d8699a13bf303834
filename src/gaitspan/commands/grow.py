"""`gaitspan grow`'s run (`grow`) and its --backend auto, settled on this machine (`settled_backend`: the check of
the options and the run both ask it)."""

from __future__ import annotations

import logging

from gaitspan.config.grow import Grow, replaced, summary_speeds

log = logging.getLogger(__name__)


def settled_backend(cmd: Grow) -> tuple[Grow, str | None]:
    """``cmd`` with --backend auto settled on this machine (`gaitspan.sim.backends.auto_backend`: warp where MuJoCo
    Warp is installed and torch sees a CUDA GPU, else cpu), and the note printed before the run when auto falls back
    to the CPU (None otherwise). The command asks the machine; the config only holds what was asked for."""
    if cmd.env.backend != "auto":
        return cmd, None
    from gaitspan.sim.backends import auto_backend

    backend, why = auto_backend()
    settled = replaced(cmd, {"env": {"backend": backend}})
    if backend != "cpu":
        return settled, None
    return settled, (f"note: --preset {cmd.preset}: {why}, so the physics runs on the CPU backend; {cmd.env.envs} "
                     "envs there are slow (--envs, --seconds for a look)")


def grow(cmd: Grow) -> int:
    """`gaitspan grow`: --backend auto settled (`settled_backend`, its note printed), the training
    (`gaitspan.train.grow.grow_command`, printing the speed each snapshot reaches:
    `gaitspan.eval.summary.snapshot_probe`), then, after a finished run and unless --no-summary, the closing table
    of the grown policy against its seed (`gaitspan.eval.summary.grow_summary`). Training sits below evaluation and
    imports none of it, so the command puts the two together. Returns the training's exit code."""
    from gaitspan.eval.summary import grow_summary, snapshot_probe
    from gaitspan.train import distributed as ddp
    from gaitspan.train.grow import grow_command, seed_file

    cmd, note = settled_backend(cmd)
    if note is not None:
        log.info(note)
    code = grow_command(cmd, probe=snapshot_probe(cmd))
    if code == 0 and cmd.summary and ddp.is_main():  # not after a NaN stop (1) or Ctrl-C (130); rank 0 prints
        print(grow_summary(cmd.env.robot, cmd.out / "policy.pt", seed_file(cmd.seed_policy, cmd.env.robot),
                           speeds=summary_speeds(cmd.env.max_speed), threads=max(cmd.env.threads, 1)))
    return code
