"""SAPIEN (CPU PhysX) grasp evaluators with the field's protocols; no render device needed."""

__all__: list[str] = []
