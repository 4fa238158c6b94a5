"""A minimal third-party intermash plugin (see ../README.md)."""
