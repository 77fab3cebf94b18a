"""The error the tools report as bad input or environment (exit 2; drake_tactile/cli.py)."""

__all__ = ["InputError", "DataError", "one_line"]


class InputError(ValueError):
    """Bad input or environment, reported as one line and exit code 2 by ``cli.run``."""


class DataError(InputError):
    """Training data that cannot make a model (values a fit overflows on): named in one line,
    exit code 2, never retrained in a loop."""


def one_line(text) -> str:
    """``text`` with its lines joined by spaces (messages are one line)."""
    return " ".join(part.strip() for part in str(text).splitlines() if part.strip())
