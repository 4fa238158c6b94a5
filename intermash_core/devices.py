"""Which device a process computes on when a Fabric launcher runs several, and what of a device a run's identity keeps.

``intermash encode`` and ``intermash data synth`` with ``--devices N`` / ``--num-nodes M`` start one process per
device through Lightning Fabric. Their components compute on the ``device`` of their config; a rank that Fabric
gave an accelerator (``cuda:K``) computes on that one instead, so ``--accelerator cuda --devices 4`` puts each
process on its own GPU rather than four on ``cuda:0``. The identities of their output folders keep only the
device's kind (``cuda:1`` and ``cuda:0`` give the same results; ``cpu`` and ``cuda`` may not), so the ranks of one
job agree on it.
"""

from __future__ import annotations

from typing import Any

__all__ = ["rank_device", "device_kind"]


def rank_device(configured: str, fabric_device: Any) -> str:
    """The device one rank computes on.

    Parameters
    ----------
    configured : str
        The component's ``device`` option (``"cpu"``, ``"cuda"``, ``"cuda:1"`` ...).
    fabric_device : torch.device or str
        ``fabric.device`` of this rank.

    Returns
    -------
    str
        ``str(fabric_device)`` when it is an accelerator (``"cuda:2"``), else ``configured``.
    """
    kind = getattr(fabric_device, "type", None) or device_kind(fabric_device)
    return str(fabric_device) if kind != "cpu" else configured


def device_kind(device: Any) -> str:
    """``"cuda:1"`` -> ``"cuda"``, ``"cpu"`` -> ``"cpu"``: the part of a device that can change a result."""
    return str(device).split(":", 1)[0]
