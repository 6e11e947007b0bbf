"""terrain_skeleton.core: the standalone engine (numpy and scipy only on the compute path).

Contour lines -> per-layer medial axis (Delaunay + one-step crust/skeleton) -> potential
residual -> pruning to a map scale -> branches, arcs between layers, spheres.
File input/output (fiona, pyproj) lives in :mod:`.io`, the command line in :mod:`.cli`.
"""
from .domain import Domain
from .levels import build_layers
from .skeleton.graph import LayerContext
from .model import (BACKGROUND, CLASS_NAMES, EXTERNAL, INTERNAL, LANDFORM_NAMES, NODE_KINDS, RIDGE,
                    UNKNOWN, VALLEY, Arcs, Branches, Cancelled, ContourLayer, InputError, LayerResult,
                    Nodes, OutputError, Params, Result, Spheres)
from .skeleton.run import compute_skeleton, run_skeleton
from .skeleton.skeleton import process_layer

__all__ = ["Arcs", "Branches", "Cancelled", "ContourLayer", "InputError", "LayerResult", "OutputError",
           "Params", "Result", "Spheres", "build_layers", "compute_skeleton", "run_skeleton", "process_layer",
           "INTERNAL", "EXTERNAL", "BACKGROUND", "CLASS_NAMES", "UNKNOWN", "RIDGE", "VALLEY",
           "LANDFORM_NAMES", "NODE_KINDS", "Nodes", "Domain", "LayerContext"]
