"""The 3D terrain skeleton (SPEC §1–§11, §14, §15): sampling, crust, skeleton, residual,
branches, terrain graph, arcs and spheres, and the run over all levels (:mod:`.run`)."""
from .run import LevelProducts, compute_skeleton, run_skeleton, skeleton_levels

__all__ = ["LevelProducts", "compute_skeleton", "run_skeleton", "skeleton_levels"]
