"""End-to-end jobs built from the registered components (``intermash quickstart``)."""

__all__: list[str] = []
