"""The one error hierarchy of intermash.

Library code raises these; only the CLI turns them into messages and exit codes. Every message says what is
wrong, where (file, field, element) and, where possible, how to fix it.

Exit codes used by the CLI: :class:`UsageError` and its subclasses -> 2, every other
:class:`IntermashError` -> 1.
"""

from __future__ import annotations

__all__ = [
    "IntermashError",
    "UsageError",
    "ConfigError",
    "UnknownComponentError",
    "DuplicateComponentError",
    "PluginError",
    "HandAssetError",
    "ObjectAssetError",
    "DataFormatError",
    "SchemaVersionError",
    "MissingDependencyError",
    "FittingError",
    "EvaluationError",
]


class IntermashError(Exception):
    """Base class of every error intermash raises on purpose."""


class UsageError(IntermashError):
    """The user asked for something that cannot work as asked (CLI exit code 2)."""


class ConfigError(UsageError):
    """A configuration value, key or file is wrong. The message names the key and the file."""


class UnknownComponentError(UsageError):
    """A component name is not registered. The message lists the known names of that kind."""

    def __init__(self, kind: str, name: str, known: list[str]):
        self.kind, self.name, self.known = kind, name, sorted(known)
        hint = ""
        close = _close_matches(name, self.known)
        if close:
            hint = f" Did you mean {', '.join(repr(c) for c in close)}?"
        shown = ", ".join(self.known[:LISTED]) or "(none)"
        if len(self.known) > LISTED:
            shown += f" and {len(self.known) - LISTED} more"
        super().__init__(f"{kind} {name!r} is not registered; known {kind}s: {shown}.{hint}")


LISTED = 40  # names an UnknownComponentError lists before "and N more" (a mesh folder may hold thousands)


class DuplicateComponentError(IntermashError):
    """Two plugins registered the same name for the same kind. The message names both sources."""

    def __init__(self, kind: str, name: str, first: str, second: str):
        self.kind, self.name = kind, name
        super().__init__(
            f"{kind} {name!r} is registered twice: first by {first}, again by {second}. "
            f"Rename one of them or disable a plugin with INTERMASH_LOAD_PLUGINS."
        )


class PluginError(IntermashError):
    """A plugin failed to load or broke the hook contract."""


class HandAssetError(UsageError):
    """A hand description (manifest, URDF, MJCF, mesh) is missing or malformed."""


class ObjectAssetError(UsageError):
    """An object mesh is missing, empty or cannot be repaired."""


class DataFormatError(UsageError):
    """A data file does not have the layout its format requires. The message names the field."""


class SchemaVersionError(DataFormatError):
    """A file written by intermash has a schema version this version cannot read."""


class MissingDependencyError(UsageError):
    """An optional dependency needed for the requested feature is not installed."""


class FittingError(IntermashError):
    """Representation fitting failed for some inputs (the message lists their indices and losses)."""


class EvaluationError(IntermashError):
    """The evaluator could not run a grasp (recorded per grasp as an error, not a failure)."""


def _close_matches(name: str, known: list[str]) -> list[str]:
    import difflib

    return difflib.get_close_matches(name, known, n=3, cutoff=0.6)
