"""Contours to a DEM through the skeleton (SPEC §16)."""
