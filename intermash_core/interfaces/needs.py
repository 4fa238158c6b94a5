"""How one component asks for what another must provide: ``require`` and ``provides``.

A component never relies on another's undeclared attributes. What it needs beyond the required interface is
either a hand capability (a name in :data:`~intermash_core.interfaces.embodiment.HAND_CAPABILITIES`, e.g.
``"kinematic_tree"``) or an optional interface class (e.g.
:class:`~intermash_core.interfaces.patches.PatchRepresentation`). :func:`require` returns it or raises a
:class:`~intermash_core.errors.UsageError` naming the component, what it lacks and what needs it.
"""

from __future__ import annotations

from typing import Any

from ..errors import UsageError

__all__ = ["require", "provides"]


def _describe(component: Any) -> str:
    name = getattr(component, "name", None)
    kind = type(component).__name__
    return f"{name!r} ({kind})" if isinstance(name, str) else kind


def provides(component: Any, what: str | type) -> bool:
    """Whether ``component`` provides ``what`` (a hand capability name or an interface class)."""
    if isinstance(what, str):
        return what in getattr(component, "capabilities", frozenset())
    return isinstance(component, what)


def require(component: Any, what: str | type, needed_by: str) -> Any:
    """What ``needed_by`` needs of ``component``.

    Parameters
    ----------
    component
        A hand, a representation or any other component.
    what : str or type
        A hand capability name (the member of that name is returned) or an interface class
        (``component`` itself is returned when it implements it).
    needed_by : str
        What needs it, for the error (e.g. ``"the SAPIEN evaluator"``).

    Returns
    -------
    object
        The capability's member, or ``component``.

    Raises
    ------
    UsageError
        ``component`` does not provide ``what``; the message names both, ``needed_by`` and the missing members.
    """
    if isinstance(what, str):
        from .embodiment import HandEmbodiment

        if not isinstance(component, HandEmbodiment):
            raise UsageError(
                f"{needed_by} needs the hand capability {what!r}, but got {_describe(component)}, which is not a "
                f"hand (HandEmbodiment)"
            )
        return component.require(what, needed_by)
    if isinstance(component, what):
        return component
    members = sorted(getattr(what, "__abstractmethods__", ()))
    missing = [m for m in members if not hasattr(component, m)]
    detail = f"; it lacks {', '.join(missing)}" if missing else ""
    raise UsageError(
        f"{_describe(component)} does not implement the {what.__name__} interface "
        f"({what.__module__}), which {needed_by} needs{detail}; declare it with "
        f"`class {type(component).__name__}(..., {what.__name__})` and implement {', '.join(members)}"
    )
