"""Domain error hierarchy. Every message names the bad value and what is allowed."""

from __future__ import annotations


class LceCarError(Exception):
    """Base of every error this package raises on purpose."""


class ParameterError(LceCarError, ValueError):
    """A parameter name or value is not allowed.

    Attributes carry the offending name and value and a description of what is allowed.
    """

    def __init__(self, name: str, value: object, allowed: str) -> None:
        self.name = name
        self.value = value
        self.allowed = allowed
        super().__init__(f"parameter {name!r}: got {value!r}; allowed: {allowed}")


class UnknownParameterError(ParameterError):
    """A parameter name that the schema does not declare."""

    def __init__(self, name: str, known: tuple[str, ...]) -> None:
        LceCarError.__init__(self, f"unknown parameter {name!r}; allowed: one of {', '.join(known)}")
        self.name = name
        self.value = None
        self.allowed = ", ".join(known)


class ConfigError(LceCarError):
    """A configuration file cannot be read or parsed."""

    def __init__(self, source: str, message: str, line: int | None = None) -> None:
        self.source = source
        self.line = line
        where = f"{source}:{line}" if line is not None else source
        super().__init__(f"{where}: {message}")


class SolverError(LceCarError):
    """A solver was asked for something it cannot do (unknown method, bad step)."""


class BagError(LceCarError):
    """A bag cannot be written, read or repaired (missing, foreign, truncated, corrupt, exists)."""
