"""Shared contract tests: plugins subclass these in their own test suites (needs pytest).

The contracts live in :mod:`intermash_core.testing.contracts`, one module per interface; this package
re-exports them (``from intermash_core.testing import EmbodimentContract``).
"""

from . import contracts
from .contracts import EmbodimentContract as EmbodimentContract
from .contracts import EvaluatorContract as EvaluatorContract
from .contracts import GeneratorContract as GeneratorContract
from .contracts import ObjectSetContract as ObjectSetContract
from .contracts import RepresentationContract as RepresentationContract

__all__ = list(contracts.__all__)
