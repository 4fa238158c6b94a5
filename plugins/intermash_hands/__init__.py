"""Hands as data: one generic embodiment for every URDF or MJCF hand, plus the ``hand`` CLI."""

__all__: list[str] = []
