"""The ``gaitspan`` command: one entry point, subcommands over typed dataclass configs (tyro), read top to bottom as
it runs: parse (`parse`), check (`gaitspan.commands.checks.check_options`), run (`run_command`, `dispatch`).

Parsing imports neither torch nor MuJoCo: every command's options are light dataclasses (``gaitspan.config`` and
``gaitspan.commands``). Dispatch lives here (`dispatch`): grow is `gaitspan.commands.grow.grow`, train-seed and
compare are configs of ``gaitspan.config`` run by the function it imports for them; the other commands run
themselves (their ``run()`` imports what it runs).
Bad input ends with one line ``error: ...`` and exit code 2: tyro's own usage errors (reflowed from its box,
`gaitspan.commands.error_lines`), values no run can use (``check_options``, before anything heavy is imported) and
every GaitSpanError; Ctrl-C ends with ``interrupted`` and exit code 130. SIGTERM (``kill``, a job scheduler, a
session's end) is taken as Ctrl-C, so a background run, which ignores SIGINT, still saves its checkpoint.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import os
import signal
import sys
import typing
from typing import Annotated

import tyro

from gaitspan.commands.checks import check_options, check_seed_first
from gaitspan.commands.error_lines import one_line, usage_error_line
from gaitspan.commands.evaluation import Curve, Eval, Play, Report
from gaitspan.commands.grow import grow
from gaitspan.commands.utilities import Assets, Export, Robots
from gaitspan.config.compare import Compare
from gaitspan.config.grow import PRESETS, Grow, current_flags
from gaitspan.config.train_seed import TrainSeed
from gaitspan.errors import GaitSpanError
from gaitspan.log import show_messages

SUBCOMMANDS = {
    "assets": Assets,
    "robots": Robots,
    "train-seed": TrainSeed,
    "grow": Grow,
    "eval": Eval,
    "report": Report,
    "play": Play,
    "export": Export,
    "curve": Curve,
    "compare": Compare,  # every method at one budget: summary.csv, figures, report
}
TRAINING_COMMANDS = (Grow, TrainSeed, Compare)


# ----------------------------------------------------------------------------- parse


def _subcommand(args: list[str]) -> str | None:
    """The subcommand a command line names (its first word that is not an option), None if none."""
    return next((a for a in args if not a.startswith("-")), None)


def grow_preset(args: list[str]) -> str:
    """The preset ``gaitspan grow ARGS`` names with --preset, the last one as argparse reads it (cpu without one; an
    unknown name is tyro's to refuse)."""
    preset = "cpu"
    for i, arg in enumerate(args):
        flag, eq, value = arg.partition("=")
        if flag == "--preset":
            value = value if eq else (args[i + 1] if i + 1 < len(args) else "")
            preset = value if value in PRESETS else "cpu"
    return preset


def commands_type(preset: str):
    """The union of subcommands tyro parses: grow over the preset's whole `Grow` instance (`PRESETS`), so every flag
    overrides that preset and --help shows its values; the others built by their classes."""
    entries = [Annotated[Grow, tyro.conf.subcommand(name, default=PRESETS[preset])] if cls is Grow else
               Annotated[typing.Any, tyro.conf.subcommand(name, constructor=cls)] for name, cls in SUBCOMMANDS.items()]
    return typing.Union[tuple(entries)]


def parse(argv: list[str] | None):
    """The parsed command; a usage error raises SystemExit(2) after printing one ``error:`` line. A grow command
    line is read in today's spelling first (`config.grow.current_flags`: the flags run folders' commands use)."""
    args = list(sys.argv[1:] if argv is None else argv)
    sub = _subcommand(args)
    captured = io.StringIO()
    try:
        if sub == "grow":
            at = args.index("grow") + 1
            args = args[:at] + current_flags(args[at:])
        with contextlib.redirect_stderr(captured):
            cmd = tyro.cli(commands_type(grow_preset(args) if sub == "grow" else "cpu"), args=args, prog="gaitspan",
                           description="GaitSpan: grow a frozen walking seed into jogging and running.")
    except GaitSpanError as err:
        print(f"error: {one_line(str(err))} (see gaitspan {sub} --help)", file=sys.stderr)
        raise SystemExit(2) from None
    except SystemExit as exit_:
        if exit_.code not in (0, None):
            named = sub if sub in SUBCOMMANDS else None  # a misspelt command: tyro's hint names the help
            print(f"error: {usage_error_line(captured.getvalue(), named)}", file=sys.stderr)
            raise SystemExit(2) from None
        raise
    sys.stderr.write(captured.getvalue())  # warnings of a successful parse, if any
    return cmd


# ----------------------------------------------------------------------------- run


def dispatch(cmd) -> int:
    """Run a parsed command and return its exit code: `gaitspan.commands.grow.grow` for grow,
    `gaitspan.train.seed_training.train_seed` for train-seed, `gaitspan.eval.comparison.run_compare` for compare
    (the last two imported only here, when they run); the other commands run themselves."""
    if isinstance(cmd, Grow):
        return grow(cmd)
    if isinstance(cmd, TrainSeed):
        from gaitspan.train.seed_training import train_seed

        return train_seed(cmd)
    if isinstance(cmd, Compare):
        from gaitspan.eval.comparison import run_compare

        return run_compare(cmd)
    return cmd.run()


def run_command(cmd) -> int:
    """`dispatch(cmd)` with its --torch-threads applied; a training command first has its seed checked
    (`check_seed_first`) and claims its --out (`gaitspan.run_folder`: refuses to mix runs, a --resume without a
    checkpoint, a second process on the folder); rank 0 claims it for all ranks."""
    if isinstance(cmd, (Eval, Report, Play)) and cmd.torch_threads:  # training commands set their own
        import torch

        torch.set_num_threads(cmd.torch_threads)
    if not isinstance(cmd, TRAINING_COMMANDS) or int(os.environ.get("RANK", "0")) != 0:
        return int(dispatch(cmd) or 0)
    from gaitspan.run_folder import claimed_run_folder, discarded_when_refused

    check_seed_first(cmd)
    if cmd.resume and isinstance(cmd, (Grow, TrainSeed)):
        from gaitspan.run_folder import check_resumed_options

        check_resumed_options(cmd.out, "grow" if isinstance(cmd, Grow) else "train_seed",
                              dataclasses.asdict(cmd.resolved()))
    checkpoints = ("compare.json", "*/last.pt") if isinstance(cmd, Compare) else ("last.pt",)
    with discarded_when_refused(cmd.out), claimed_run_folder(  # a seed refused at start leaves no empty run folder
            cmd.out, resume=cmd.resume, overwrite=cmd.overwrite, checkpoints=checkpoints,
            lock=not isinstance(cmd, Compare)):  # compare locks each method's folder
        return int(dispatch(cmd) or 0)


def _terminate_as_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """The ``gaitspan`` command: parse ``argv`` (default sys.argv[1:]), check, run; returns the exit code (0, 1 a
    run that failed, 2 bad input in one ``error:`` line, 130 interrupted). The library's messages print on stdout
    (`gaitspan.log.show_messages`). Under torchrun it does not return (`_exit_rank`)."""
    show_messages()
    if int(os.environ.get("WORLD_SIZE", "1")) > 1:  # launched by torchrun: one process per rank
        _exit_rank(argv)
    signal.signal(signal.SIGTERM, _terminate_as_interrupt)  # (under torchrun the launcher owns SIGTERM)
    return _run(argv)


def _run(argv: list[str] | None) -> int:
    try:
        cmd = parse(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)
    try:
        check_options(cmd)
        if int(os.environ.get("WORLD_SIZE", "1")) > 1:
            from gaitspan.train.distributed import init_distributed

            init_distributed()
        return run_command(cmd)
    except GaitSpanError as err:  # bad input: one clear line, no traceback
        print(f"error: {one_line(str(err))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # what a run had saved stays saved (runners checkpoint on Ctrl-C)
        print("interrupted", file=sys.stderr)
        return 130


def _exit_rank(argv: list[str] | None) -> typing.NoReturn:
    """One torchrun rank: run, destroy the process group, flush, then leave with ``os._exit``. A rank left to the
    interpreter's normal exit could abort after a finished run (SIGABRT, "terminate called without an active
    exception": a C++ thread of the collective backends still joinable when static objects are destroyed), which
    torchrun reports as a failed run; ``os._exit`` skips those destructors. A crash still prints its traceback."""
    import traceback

    from gaitspan.train.distributed import shutdown

    code = 1
    try:
        code = _run(argv)
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else int(exit_.code is not None)
    except BaseException:  # noqa: BLE001 - printed, then the rank exits 1
        traceback.print_exc()
    finally:
        try:
            shutdown()
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)


if __name__ == "__main__":
    sys.exit(main())
