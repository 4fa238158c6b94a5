"""The built-in hands' authoring code: shape primitives, a URDF builder, one module per hand."""

from .allegro import allegro
from .barrett import barrett
from .builder import Hand
from .human import human
from .shadow import shadow

__all__ = ["Hand", "allegro", "barrett", "human", "shadow"]
