"""Shared contract tests: plugins subclass these in their own test suites (needs pytest)."""

from .contracts import (
    EmbodimentContract,
    EvaluatorContract,
    GeneratorContract,
    ObjectSetContract,
    RepresentationContract,
)

__all__ = [
    "EmbodimentContract",
    "RepresentationContract",
    "GeneratorContract",
    "EvaluatorContract",
    "ObjectSetContract",
]
