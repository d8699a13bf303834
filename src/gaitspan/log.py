"""Progress and diagnostic messages go through `logging`: each module logs to ``logging.getLogger(__name__)``
(below the ``gaitspan`` logger) and prints nothing itself. Command output (result tables, ``wrote PATH``,
``grown policy: PATH``, the report's plan) stays ``print``; tqdm progress bars stay tqdm's.

`show_messages()` is what the ``gaitspan`` command sets up (`gaitspan.cli.main`): every message of INFO and
above, as its bare text on stdout, which is what these messages were when they were prints, so the command's
output is unchanged. A script that drives the library directly and wants the same lines calls it too; without
it a library user sees WARNING and above on stderr (logging's default).
"""

from __future__ import annotations

import logging
import sys

ROOT = "gaitspan"


class StdoutHandler(logging.StreamHandler):
    """A StreamHandler on whatever ``sys.stdout`` is when a record is emitted (a redirect, pytest's capture), so
    messages and prints interleave in one stream in the order they were made."""

    def __init__(self) -> None:
        super().__init__(sys.stdout)

    @property
    def stream(self):
        """The live sys.stdout."""
        return sys.stdout

    @stream.setter
    def stream(self, value) -> None:
        """Ignored (StreamHandler.__init__ assigns it): the live sys.stdout is used instead."""


def show_messages(level: int = logging.INFO) -> logging.Logger:
    """Print the ``gaitspan`` loggers' messages of ``level`` and above on stdout, as bare text (no level or
    logger name); idempotent (one handler however often it is called). Returns the ``gaitspan`` logger."""
    logger = logging.getLogger(ROOT)
    if not any(isinstance(h, StdoutHandler) for h in logger.handlers):
        handler = StdoutHandler()
        handler.setFormatter(logging.Formatter("%(message)s"))
        logger.addHandler(handler)
    logger.setLevel(level)
    return logger
