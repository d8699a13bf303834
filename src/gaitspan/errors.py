"""User-facing errors: the CLI prints these as one line (no traceback)."""


class GaitSpanError(Exception):
    """Bad input a user can fix: unknown robot, wrong observation size, missing asset, corrupt checkpoint."""


class ObservationSizeError(GaitSpanError, ValueError):
    """The observation width does not match what the policy was trained on."""
