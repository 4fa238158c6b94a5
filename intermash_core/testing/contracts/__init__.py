"""Contract tests every plugin of a kind must pass, one module per interface of :mod:`intermash_core.interfaces`.

Subclass one in a test module and provide the factory; pytest collects the inherited tests::

    class TestAllegro(EmbodimentContract):
        hand_name = "allegro"

Each contract documents its tolerances. They use only the public interfaces.

Modules
-------
* :mod:`.embodiment`: :class:`EmbodimentContract` (hands);
* :mod:`.representation`: :class:`RepresentationContract`;
* :mod:`.generator`: :class:`GeneratorContract`;
* :mod:`.evaluator`: :class:`EvaluatorContract`;
* :mod:`.objects`: :class:`ObjectSetContract`.
"""

from __future__ import annotations

from .embodiment import EmbodimentContract
from .evaluator import EvaluatorContract
from .generator import GeneratorContract
from .objects import ObjectSetContract
from .representation import RepresentationContract

__all__ = [
    "EmbodimentContract",
    "RepresentationContract",
    "GeneratorContract",
    "EvaluatorContract",
    "ObjectSetContract",
]
