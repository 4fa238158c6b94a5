"""Object sets: the built-in procedural objects and any folder of mesh files (checked, repaired, centred)."""
