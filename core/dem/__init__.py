"""Contours to a DEM through the skeleton (SPEC §16): the TIN (:mod:`.tin`), rays (:mod:`.rays`),
the heighted skeleton points (:mod:`.points`), the surface (:mod:`.surface`), the grid
(:mod:`.grid`) and the run (:mod:`.run`)."""
from .grid import CopiedGrid
from .run import DemParams, DemRunReport, run_dem
from .surface import DemReport, build_surface

__all__ = ["CopiedGrid", "DemParams", "DemReport", "DemRunReport", "build_surface", "run_dem"]
