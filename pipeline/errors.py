"""The error vocabulary of railvib.

:class:`InputError` is bad input (a file, a channel, a config key): the CLI
prints ``railvib: error: <message>`` and exits 2. Anything else escaping a
command is an internal error (exit 1). Messages name the file, channel or key
at fault and, where there is one, the value and what was expected.
"""

from __future__ import annotations


class InputError(Exception):
    """Bad input or usage: exit 2 with one line naming the file, channel or key."""


class ConfigError(InputError):
    """A config file that does not parse or validate."""


class IngestError(InputError):
    """A data file that cannot be read as a run."""


def check_option(name: str, value: object, allowed: tuple[object, ...]) -> None:
    """Raise :class:`InputError` unless ``value`` is one of ``allowed``."""
    if value not in allowed:
        raise InputError(f"{name}={value!r} must be one of {', '.join(map(repr, allowed))}")
