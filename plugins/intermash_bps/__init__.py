"""BPS baseline: per fixed anchor, the offset to the nearest hand and object surface points."""
