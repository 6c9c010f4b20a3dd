"""Exception classes for armsmc.

Every error a user can cause is one of these; the CLI turns them into one line on stderr and
exit code 2. They derive from the builtin classes a Python user would expect to catch.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable


class ArmsmcError(Exception):
    """Base class of every error armsmc raises on purpose."""


class ParameterError(ArmsmcError, ValueError):
    """A parameter has a value outside what is allowed (names the parameter)."""


class ConfigError(ArmsmcError, ValueError):
    """A configuration file or option could not be understood."""


class ExpressionError(ArmsmcError, ValueError):
    """A user expression (reference trajectory) is not in the allowed language."""


class BuildError(ArmsmcError, RuntimeError):
    """Generated code could not be compiled or loaded."""


class OutputError(ArmsmcError, OSError):
    """An output path cannot be written (names the path and the reason)."""


class BusyError(ArmsmcError, RuntimeError):
    """A file is in use by another armsmc process (its lock is held)."""


class ArmsmcNote(UserWarning):
    """Something armsmc did that a user should know, not an error (the CLI prints it as one
    line ``armsmc: note: …``)."""


class ArmFileWarning(ArmsmcNote):
    """An arm file read with a note: something it says is taken in a stated way (a URDF's
    ``effort="0"`` as no limit, an inertia that is not a real body's but keeps ``B``
    positive definite, a mimic joint locked)."""


#: Longest echo of a user value in an error message (characters of its ``repr``).
ECHO_LIMIT = 200


def shorten(value: object, limit: int = ECHO_LIMIT, *, quote: bool = True) -> str:
    """``repr(value)`` (``str`` with ``quote=False``), cut to about ``limit`` characters: a
    user value echoed in an error message never makes the message much longer than a line.

    Examples
    --------
    >>> shorten("x" * 1000, limit=20)
    "'xxxxxxxxxxxxxxxxxxx... (1000 characters)"
    >>> shorten(1.5)
    '1.5'
    """
    if isinstance(value, str):  # do not build the whole repr of a huge string
        head = value[: limit + 1]
        text, size = (repr(head) if quote else head), f"{len(value)} characters"
        if len(value) <= limit and len(text) <= limit + 2:
            return text
    else:
        text = repr(value) if quote else str(value)
        size = f"{len(text)} characters"
        if len(text) <= limit:
            return text
    return f"{text[:limit]}... ({size})"


class CacheError(ArmsmcError, RuntimeError):
    """The cache folder is not private (others could write to it) or is not a folder."""


def closest(name: str, allowed: Iterable[str]) -> str:
    """Return ``" (did you mean 'x'?)"`` for the closest allowed name, or ``""``.

    Case is ignored when the exact spelling has no close match (``NSMC-EGWO`` →
    ``nsmc-egwo``, ``m2`` → ``M2``).
    """
    if len(name) > ECHO_LIMIT:  # no name that long is allowed, and difflib would be slow
        return ""
    allowed = list(allowed)
    match = difflib.get_close_matches(name, allowed, n=1, cutoff=0.6)
    if not match:
        lower = {a.lower(): a for a in allowed}
        if name.lower() in lower:
            match = [lower[name.lower()]]
        else:
            folded = difflib.get_close_matches(name.lower(), list(lower), n=1, cutoff=0.6)
            match = [lower[folded[0]]] if folded else []
    return f" (did you mean {match[0]!r}?)" if match else ""


def check_choice(arg: str, value: object, allowed: Iterable[str]) -> str:
    """Validate that ``value`` is one of ``allowed`` and return it.

    Raises
    ------
    ParameterError
        Naming ``arg``, the allowed values, the value given and the closest match.
    """
    allowed = list(allowed)
    if not isinstance(value, str) or value not in allowed:
        hint = closest(value, allowed) if isinstance(value, str) else ""
        raise ParameterError(
            f"{arg} must be one of {', '.join(allowed)}; got {shorten(value)}{hint}"
        )
    return value


# --------------------------------------------------------------------------- values


def _real(owner: str, name: str, value: object) -> float:
    """Return ``value`` as a float, or raise naming ``owner.name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{owner}.{name} must be a real number; got {shorten(value)}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{owner}.{name} must be finite; got {shorten(value)}")
    return value


def positive(owner: str, name: str, value: object) -> float:
    """Validate a finite, strictly positive real number."""
    v = _real(owner, name, value)
    if v <= 0.0:
        raise ParameterError(f"{owner}.{name} must be > 0; got {shorten(value)}")
    return v


def nonnegative(owner: str, name: str, value: object) -> float:
    """Validate a finite real number >= 0."""
    v = _real(owner, name, value)
    if v < 0.0:
        raise ParameterError(f"{owner}.{name} must be >= 0; got {shorten(value)}")
    return v


def finite(owner: str, name: str, value: object) -> float:
    """Validate a finite real number."""
    return _real(owner, name, value)
