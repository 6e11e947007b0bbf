"""A picture of a result GeoPackage: one level in plan, and in 3D the structure lines (or the kept
skeleton) over the contours at their heights.

``python -m terrain_skeleton.core.pictures.skeleton RESULT.gpkg -o RESULT.png [--level Z]``
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

CLASS_COLOURS = {"internal": "#d62728", "external": "#1f77b4", "background": "#2ca02c"}
#: kept skeleton by landform (SPEC §15): ridges and valleys in two colours
LANDFORM_COLOURS = {"ridge": "#c0392b", "valley": "#1f5fbf", "unknown": "#9a9a9a"}


def _lines(path, layer):
    import fiona
    with fiona.open(path, layer=layer) as src:
        for feat in src:
            yield np.asarray(feat.geometry.coordinates, dtype=float), dict(feat.properties)


def _terrain_3d(ax3, gpkg, crust, skeleton, nodes) -> str:
    """The 3D panel: the contours stacked at their heights in light grey and, when the file has
    them, the structure lines (SPEC §18) in 3D, wider with their order; without structure lines
    the kept skeleton by landform. Heights are exaggerated so the levels stand apart. Returns
    the panel's title."""
    import pyogrio
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    from .structure import STYLE, read_lines
    ax3.add_collection3d(Line3DCollection([g for g, _ in crust], colors="#7a7a7a", linewidths=0.35,
                                          alpha=0.6))
    layers = set(pyogrio.list_layers(gpkg)[:, 0])
    if {"valleys", "ridges"} <= layers:
        counts = {}
        for name in ("ridges", "valleys"):
            lines, fields = read_lines(gpkg, name, include_z=True)
            counts[name] = len(lines)
            colour, base, step = STYLE[name]
            order = np.asarray(fields.get("order", np.ones(len(lines))), dtype=float)
            if lines:
                ax3.add_collection3d(Line3DCollection(lines, colors=colour,
                                                      linewidths=base + step * (order - 1)))
        title = (f"3D: {counts['valleys']:,} valley lines (blue), {counts['ridges']:,} ridge lines "
                 "(brown) over the contours")
    else:
        for lf, colour in LANDFORM_COLOURS.items():
            segs = [g for g, p in skeleton if p.get("landform", "unknown") == lf]
            if segs:
                ax3.add_collection3d(Line3DCollection(segs, colors=colour, linewidths=0.6,
                                                      alpha=0.9 if lf != "unknown" else 0.4))
        title = "3D: kept branches (ridges red, valleys blue) over the contours"
    for kind, marker, colour in (("summit", "^", "#c0392b"), ("pit", "v", "#1f5fbf")):
        pts = np.array([g for g, p in nodes if p["kind"] == kind]).reshape(-1, 3)
        if len(pts):
            ax3.scatter(pts[:, 0], pts[:, 1], pts[:, 2], marker=marker, s=24, c=colour,
                        edgecolors="black", linewidths=0.4, depthshade=False)
    pts = np.concatenate([g for g, _ in crust])
    lo, hi = pts.min(axis=0), np.maximum(pts.max(axis=0), pts.min(axis=0) + 1e-9)
    ax3.set_xlim(lo[0], hi[0])
    ax3.set_ylim(lo[1], hi[1])
    ax3.set_zlim(lo[2], hi[2])
    span = hi - lo
    # the height axis 0.6 of the longer side, whatever the relief, so the levels stand apart
    ax3.set_box_aspect((span[0], span[1], 0.6 * max(span[0], span[1])))
    n_s = sum(p["kind"] == "summit" for _, p in nodes)
    n_p = sum(p["kind"] == "pit" for _, p in nodes)
    return title + f",\n{n_s:,} summits, {n_p:,} pits"


def render(gpkg: str, png: str, level: float | None = None) -> float:
    """Draw ``gpkg`` into ``png``; returns the level shown in plan."""
    import matplotlib
    matplotlib.use("Agg")
    import fiona
    import matplotlib.pyplot as plt
    import pyogrio
    from matplotlib.collections import LineCollection
    skeleton = list(_lines(gpkg, "skeleton"))
    nodes = []
    if "nodes" in fiona.listlayers(gpkg):
        with fiona.open(gpkg, layer="nodes") as src:
            nodes = [(np.asarray(f.geometry.coordinates, dtype=float), dict(f.properties)) for f in src]
    pruned = list(_lines(gpkg, "pruned"))
    crust = list(_lines(gpkg, "crust"))
    n_arcs = int(pyogrio.read_info(gpkg, layer="arcs")["features"]) if "arcs" in fiona.listlayers(gpkg) else 0
    levels = sorted({p["elevation"] for _, p in crust})
    if not levels:
        raise SystemExit(f"{gpkg}: no contours in the crust layer")
    if level is None:
        # a telling level: the most kept internal skeleton (inside closed contours), then the
        # most kept skeleton of any class
        score: dict[float, tuple[float, float]] = {}
        for _, p in skeleton:
            s_int, s_all = score.get(p["elevation"], (0.0, 0.0))
            score[p["elevation"]] = (s_int + (p["length"] if p["class"] == "internal" else 0.0),
                                     s_all + p["length"])
        level = max(score, key=lambda e: score[e]) if score else levels[len(levels) // 2]
    fig = plt.figure(figsize=(16, 8), dpi=110)
    ax = fig.add_subplot(1, 2, 1)
    at = [g[:, :2] for g, p in crust if p["elevation"] == level]
    ax.add_collection(LineCollection(at, colors="black", linewidths=1.2, label="contours"))
    ax.add_collection(LineCollection([g[:, :2] for g, p in pruned if p["elevation"] == level],
                                     colors="#bbbbbb", linewidths=0.5, label="pruned"))
    for lf, colour in LANDFORM_COLOURS.items():
        sel = [g[:, :2] for g, p in skeleton if p["elevation"] == level and p.get("landform", "unknown") == lf]
        ax.add_collection(LineCollection(sel, colors=colour, linewidths=1.2, label=f"kept {lf}"))
    for kind, marker, colour in (("summit", "^", "#c0392b"), ("pit", "v", "#1f5fbf")):
        pts = np.array([g[:2] for g, p in nodes if p["kind"] == kind]).reshape(-1, 2)
        if len(pts):
            ax.scatter(pts[:, 0], pts[:, 1], marker=marker, s=28, c=colour, edgecolors="black",
                       linewidths=0.5, zorder=5, label=f"{kind}s (all levels)")
    if at:
        allxy = np.concatenate(at)
        lo, hi = allxy.min(axis=0), allxy.max(axis=0)
        pad = 0.08 * (hi - lo).max()
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.ticklabel_format(useOffset=False, style="plain")
    ax.tick_params(axis="x", labelrotation=30)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, borderaxespad=0.0)
    ax.set_title(f"level {level:g}: contours, ridges and valleys (kept skeleton),\npruned branches")
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    title = _terrain_3d(ax3, gpkg, crust, skeleton, nodes)
    ax3.set_title(title + f" (the file: {len(skeleton):,} kept branches, {n_arcs:,} arcs)")
    ax3.view_init(elev=28, azim=-55)
    fig.tight_layout()
    fig.savefig(png)
    plt.close(fig)
    return level


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="terrain-skeleton-picture", description=__doc__.splitlines()[0])
    p.add_argument("gpkg")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--level", type=float)
    a = p.parse_args(argv)
    level = render(a.gpkg, a.output, a.level)
    print(f"wrote {a.output} (plan view of level {level:g})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
