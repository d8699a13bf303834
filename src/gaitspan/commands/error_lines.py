"""Error lines: every refusal of the ``gaitspan`` command is one line ``error: ...``; tyro's usage error, a box over
several lines, is reflowed into one (`usage_error_line`), and any message loses its line breaks (`one_line`)."""

from __future__ import annotations

import re


def _suggestions(text: str, subcommand: str | None) -> list[str]:
    """The flags of tyro's "Perhaps you meant:" list that belong to ``subcommand`` (tyro lists every command's
    look-alikes, each with its help and "in gaitspan CMD --help"); all of them where no command is named."""
    inner = [re.sub(r"^[│ ]?\s?", "", raw.rstrip().removesuffix("│").rstrip()) for raw in text.splitlines()]
    if "Perhaps you meant:" not in [line.strip() for line in inner]:
        return []
    flags: dict[str, set[str]] = {}
    current = None
    for line in inner[[line.strip() for line in inner].index("Perhaps you meant:") + 1:]:
        stripped = line.strip()
        if stripped and set(stripped) <= {"─"}:
            break
        if re.match(r"^\s{2,6}--", line):
            current = stripped.split()[0].rstrip(",")
            flags.setdefault(current, set())
        elif current and (found := re.match(r"in gaitspan ([\w-]+) --help", stripped)):
            flags[current].add(found.group(1))
    return [f for f, commands in flags.items() if not commands or subcommand in commands]


def usage_error_line(text: str, subcommand: str | None = None) -> str:
    """tyro's usage error, printed as a box over several lines, as one line: Python's parse messages in words
    (not "invalid literal for int() with base 10"), look-alike flags of this subcommand only, and its --help.
    ``subcommand``: the subcommand the command line names, None where it names none that exists."""
    segments, current = [], []
    for raw in text.splitlines():
        line = raw.strip()
        if line.startswith(("╭", "╰")):
            continue
        line = line.strip("│").strip()
        if line and set(line) <= {"─"}:
            segments.append(" ".join(current))
            current = []
        elif line:
            current.append(line)
    segments.append(" ".join(current))
    segments = [s for s in segments if s]
    hint = next((s for s in segments if s.startswith("For full helptext")), "")
    body = [s for s in segments if s is not hint and not s.startswith(("Argument helptext", "Perhaps you meant"))]
    message = ". ".join(s.rstrip(".") for s in body) or text.strip().replace("\n", " ")
    message = re.sub(r"Error parsing (--[\w.-]+): invalid literal for int\(\) with base 10: ('[^']*')",
                     r"\1: \2 is not a whole number", message)
    message = re.sub(r"Error parsing (--[\w.-]+): could not convert string to float: ('[^']*')",
                     r"\1: \2 is not a number", message)
    # A config's own check (its __post_init__, `errors.ConfigError`) says which option; tyro prefixes the inner
    # class name ("Error parsing __tyro-dummy-inner__.actor: ...").
    message = re.sub(r"Error parsing (?!--)[\w.-]+: ", "", message)
    suggested = _suggestions(text, subcommand)
    if suggested:
        message += f". Perhaps you meant {' or '.join(suggested)}"
    help_cmd = re.search(r"(?:run:?|see)\s+(.+?--help)", hint)
    if subcommand is not None:
        help_cmd = f"gaitspan {subcommand} --help"
    elif help_cmd:
        help_cmd = help_cmd.group(1)
    return message + (f" (see {help_cmd})" if help_cmd else "")


def one_line(text: str) -> str:
    """An error message as one line: its lines joined with '; ' (a message never spans lines on the terminal)."""
    return "; ".join(line.strip() for line in text.strip().splitlines() if line.strip()) or "unknown error"
