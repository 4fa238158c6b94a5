"""hookimpls of the ``bps`` plugin."""

from __future__ import annotations

from intermash_core import hookimpl


def _make(cfg):
    from .representation import BPS

    return BPS(cfg)


@hookimpl
def register_representations(register):
    from .representation import BPSConfig

    register(
        "bps",
        _make,
        config=BPSConfig,
        description="BPS baseline: nearest-point offsets from the same anchors",
    )
