"""intermash core: hook specs, plugin manager, registries, interfaces, typed data and files.

Importing this package is cheap: it imports neither torch, SAPIEN nor Lightning.
"""

from .config import create
from .errors import (
    ConfigError,
    DataFormatError,
    DuplicateComponentError,
    HandAssetError,
    IntermashError,
    UnknownComponentError,
    UsageError,
)
from .grasp_file import load_grasps, save_grasps
from .hookspecs import hookimpl
from .registry import get_registry
from .types import EvalSummary, GraspBatch, GraspResult, ObjectMesh

__all__ = [
    "hookimpl",
    "get_registry",
    "create",
    "GraspBatch",
    "ObjectMesh",
    "GraspResult",
    "EvalSummary",
    "load_grasps",
    "save_grasps",
    "IntermashError",
    "UsageError",
    "ConfigError",
    "UnknownComponentError",
    "DuplicateComponentError",
    "HandAssetError",
    "DataFormatError",
]

__version__ = "0.1.0"
