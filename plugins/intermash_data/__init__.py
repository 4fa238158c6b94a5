"""Data: the object library, grasp synthesis for any hand, public dataset importers, token datasets."""

__all__: list[str] = []
