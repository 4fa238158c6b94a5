"""Importers/exporters of public grasp dataset formats, into one internal grasp schema."""
