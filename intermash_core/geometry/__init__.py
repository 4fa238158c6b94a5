"""Geometry shared by every plugin: rotations, sampling, distances (torch; imported on use)."""
