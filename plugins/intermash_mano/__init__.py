"""MANO: a differentiable linear-blend-skinning human hand from a user-supplied MANO model file."""

__all__: list[str] = []
