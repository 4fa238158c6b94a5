"""Abstract interfaces every component implements (documented with shapes; see ``docs/architecture.md``)."""

from .embodiment import HandEmbodiment, SurfaceSamples
from .evaluator import EvalReport, Evaluator
from .generator import Generator
from .ik import IKSolver, solve_token_shards
from .kinematics import KinematicTree, LinkInertial, TreeJoint
from .needs import provides, require
from .objects import GraspFormat, ObjectSet, object_set_reference, resolve_object_set
from .patches import HandPatches, PatchRepresentation
from .representation import DecodedGeometry, EncodedTokens, FeatureGroup, Representation, TokenLayout

__all__ = [
    "HandEmbodiment",
    "SurfaceSamples",
    "Representation",
    "TokenLayout",
    "FeatureGroup",
    "EncodedTokens",
    "DecodedGeometry",
    "Generator",
    "IKSolver",
    "solve_token_shards",
    "Evaluator",
    "EvalReport",
    "ObjectSet",
    "GraspFormat",
    "resolve_object_set",
    "object_set_reference",
    "KinematicTree",
    "LinkInertial",
    "TreeJoint",
    "PatchRepresentation",
    "HandPatches",
    "require",
    "provides",
]
