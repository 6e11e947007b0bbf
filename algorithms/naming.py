"""Names of the loaded outputs in the layer tree: the input's name, what the layer is and what
sets the run apart from the defaults ("baranja — skeleton 1:50 000"), so that runs with other
parameters can be told apart (the files' own layer names stay those of SPEC §13)."""
from __future__ import annotations

import math

DASH = " — "


def scale_text(denominator: float) -> str:
    """``1:50 000``: a map scale with a space between thousands."""
    return "1:" + f"{round(float(denominator)):,}".replace(",", " ")


def number_text(value: float) -> str:
    """A parameter's value as it reads best (``10``, ``2.5``, ``0.25``)."""
    value = float(value)
    if math.isfinite(value) and value == round(value):
        return f"{value:.0f}"
    return f"{value:.3g}"


def output_name(source: str | None, what: str, details=()) -> str:
    """``source — what details``; details that are empty are left out."""
    text = " ".join([what] + [d for d in details if d])
    return f"{source}{DASH}{text}" if source else text[:1].upper() + text[1:]


def skeleton_details(params, defaults) -> list[str]:
    """What sets a skeleton run apart: its pruning (always), and the parameters that differ
    from ``defaults`` (a :class:`~..core.model.Params` with the door's defaults)."""
    if params.threshold is not None:
        out = [f"residual ≥ {number_text(params.threshold)}"]
    elif params.source_scale != defaults.source_scale:
        out = [f"{scale_text(params.source_scale)} → {scale_text(params.target_scale)}"]
    else:
        out = [scale_text(params.target_scale)]
    if params.threshold is None and params.svo_mm != defaults.svo_mm:
        out.append(f"D {number_text(params.svo_mm)} mm")
    if params.mode == "points":
        out.append("from points")
    if not params.medial_sampling:
        out.append("no medial sampling")
    return out


def structure_details(params, defaults, min_area=None) -> list[str]:
    """What sets the structure lines of a run apart: they are drawn from the kept skeleton, so
    the skeleton's details (:func:`skeleton_details`), then the minimum contributing area when
    given."""
    out = skeleton_details(params, defaults)
    if min_area is not None:
        out.insert(1, f"area ≥ {number_text(min_area)}")
    return out


def generalize_details(params, defaults) -> list[str]:
    """What sets a generalization apart: its target (always), method and safety if changed."""
    if params.svo is not None:
        out = [f"SVO {number_text(params.svo)}"]
    else:
        out = [scale_text(params.target_scale)]
        if params.source_scale != defaults.source_scale:
            out = [f"{scale_text(params.source_scale)} → {scale_text(params.target_scale)}"]
        if params.svo_mm != defaults.svo_mm:
            out.append(f"D {number_text(params.svo_mm)} mm")
    if params.method != defaults.method:
        out.append(f"({params.method})")
    if not params.topology:
        out.append("crossings allowed")
    if params.drop_small_rings:
        out.append("small rings dropped")
    return out


def dem_details(cell: float, cap: float, default_cap: float, grid_of: str | None = None) -> list[str]:
    """What sets a DEM apart: its cell size (always), the cap if changed, a copied grid."""
    out = [f"{number_text(cell)} m" if grid_of is None else f"on {grid_of}'s grid"]
    if cap == 0:
        out.append("plain TIN")
    elif cap != default_cap:
        out.append(f"cap {number_text(cap)}")
    return out


def is_temporary(dest) -> bool:
    """Is ``dest`` a temporary output (a memory layer, or a file in Processing's temporary
    folder, named like OUTPUT.tif)?"""
    import os

    from qgis.core import QgsProcessingUtils
    text = str(dest or "")
    if text.startswith("memory:") or "|" not in text and not os.path.isabs(text.split("|")[0]):
        return True
    folder = os.path.realpath(QgsProcessingUtils.tempFolder())
    return os.path.realpath(text.split("|")[0]).startswith(folder + os.sep)


def name_details(details, dest, name) -> None:
    """Give the loaded layer ``name``: always for a temporary output (QGIS would call it after
    its file, OUTPUT), for a file the user named only if they did not ask QGIS to name layers
    after their files (Processing's "prefer file name" setting)."""
    details.name = name
    details.forceName = is_temporary(dest)


def set_name(context, dest, name) -> None:
    """Name ``dest`` in the layer tree if QGIS is going to load it."""
    if dest and context.willLoadLayerOnCompletion(dest):
        name_details(context.layerToLoadOnCompletionDetails(dest), dest, name)
