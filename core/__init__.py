"""terrain_skeleton.core: the standalone engine (numpy and scipy only on the compute path).

One run per product, each the one both doors (the command lines, QGIS) call:

- :func:`run_skeleton` (:class:`SkeletonParams` -> :class:`RunReport`): contour lines -> per-level
  medial axis (Delaunay + one-step crust/skeleton) -> potential residual -> pruning to a map
  scale -> branches, nodes, arcs between levels, spheres; :func:`compute_skeleton` gives the
  whole result in memory.
- :func:`run_dem` (:class:`DemParams` -> :class:`DemRunReport`): a DEM through the skeleton.
- :func:`run_generalize` (:class:`GeneralizeParams` -> :class:`GeneralizeReport`): Li–Openshaw
  generalization that never makes contours cross.

Each takes a file path or contours already read, and a path to write or a writer. Reading and
writing files lives in :mod:`.io`, the command lines in :mod:`.cli`.
"""
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .dem import DemParams, DemRunReport, run_dem
    from .domain import Domain
    from .generalize import GeneralizeParams, GeneralizeReport, run_generalize
    from .levels import build_layers
    from .model import (
                        BACKGROUND,
                        CLASS_NAMES,
                        EXTERNAL,
                        INTERNAL,
                        LANDFORM_NAMES,
                        NODE_KINDS,
                        RIDGE,
                        UNKNOWN,
                        VALLEY,
                        Arcs,
                        Branches,
                        Cancelled,
                        ContourLayer,
                        Contours,
                        InputError,
                        LayerResult,
                        Nodes,
                        OutputError,
                        Params,
                        Result,
                        SkeletonParams,
                        Spheres,
    )
    from .report import ReadReport, RunReport
    from .skeleton import compute_skeleton, run_skeleton
    from .source import ContoursSource

#: where each name of the package is defined: imported when first asked for, so that a console
#: script loads only the runs it makes (terrain-dem neither the skeleton's nor the
#: generalization's modules)
_HOME = {
    **dict.fromkeys(("DemParams", "DemRunReport", "run_dem"), ".dem"),
    "Domain": ".domain",
    **dict.fromkeys(("GeneralizeParams", "GeneralizeReport", "run_generalize"), ".generalize"),
    "build_layers": ".levels",
    **dict.fromkeys(("BACKGROUND", "CLASS_NAMES", "EXTERNAL", "INTERNAL", "LANDFORM_NAMES", "NODE_KINDS", "RIDGE",
                     "UNKNOWN", "VALLEY", "Arcs", "Branches", "Cancelled", "ContourLayer", "Contours", "InputError",
                     "LayerResult", "Nodes", "OutputError", "Params", "Result", "SkeletonParams", "Spheres"), ".model"),
    **dict.fromkeys(("ReadReport", "RunReport"), ".report"),
    **dict.fromkeys(("compute_skeleton", "run_skeleton"), ".skeleton"),
    "ContoursSource": ".source",
}


def __getattr__(name: str):
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib
    value = getattr(importlib.import_module(home, __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_HOME))


__all__ = ["run_skeleton", "run_dem", "run_generalize", "compute_skeleton",
           "SkeletonParams", "Params", "DemParams", "GeneralizeParams",
           "RunReport", "DemRunReport", "GeneralizeReport", "ReadReport",
           "InputError", "OutputError", "Cancelled",
           "Contours", "ContourLayer", "ContoursSource", "Domain", "build_layers",
           "Result", "LayerResult", "Branches", "Nodes", "Arcs", "Spheres",
           "INTERNAL", "EXTERNAL", "BACKGROUND", "CLASS_NAMES", "UNKNOWN", "RIDGE", "VALLEY",
           "LANDFORM_NAMES", "NODE_KINDS"]
