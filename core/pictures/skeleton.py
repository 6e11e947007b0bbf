"""A picture of a result GeoPackage: one layer in plan, and the 3D skeleton with its arcs.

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


def render(gpkg: str, png: str, level: float | None = None, max_arcs: int = 20000) -> float:
    """Draw ``gpkg`` into ``png``; returns the level shown in plan."""
    import matplotlib
    matplotlib.use("Agg")
    import fiona
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from mpl_toolkits.mplot3d.art3d import Line3DCollection
    skeleton = list(_lines(gpkg, "skeleton"))
    nodes = []
    if "nodes" in fiona.listlayers(gpkg):
        with fiona.open(gpkg, layer="nodes") as src:
            nodes = [(np.asarray(f.geometry.coordinates, dtype=float), dict(f.properties)) for f in src]
    pruned = list(_lines(gpkg, "pruned"))
    crust = list(_lines(gpkg, "crust"))
    arcs = list(_lines(gpkg, "arcs"))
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
    for lf, colour in LANDFORM_COLOURS.items():
        segs = [g for g, p in skeleton if p.get("landform", "unknown") == lf]
        if segs:
            ax3.add_collection3d(Line3DCollection(segs, colors=colour, linewidths=0.6,
                                                  alpha=0.9 if lf != "unknown" else 0.4))
    for kind, marker, colour in (("summit", "^", "#c0392b"), ("pit", "v", "#1f5fbf")):
        pts = np.array([g for g, p in nodes if p["kind"] == kind]).reshape(-1, 3)
        if len(pts):
            ax3.scatter(pts[:, 0], pts[:, 1], pts[:, 2], marker=marker, s=24, c=colour,
                        edgecolors="black", linewidths=0.4, depthshade=False)
    if arcs:
        step = max(1, len(arcs) // max_arcs)
        ax3.add_collection3d(Line3DCollection([g for g, _ in arcs[::step]], colors="#555555",
                                              linewidths=0.15, alpha=0.25))
    pts = np.concatenate([g for g, _ in crust])
    ax3.set_xlim(pts[:, 0].min(), pts[:, 0].max())
    ax3.set_ylim(pts[:, 1].min(), pts[:, 1].max())
    ax3.set_zlim(pts[:, 2].min(), pts[:, 2].max())
    n_s = sum(p["kind"] == "summit" for _, p in nodes)
    n_p = sum(p["kind"] == "pit" for _, p in nodes)
    ax3.set_title(f"3D skeleton: {len(skeleton):,} kept branches (ridges red, valleys blue),\n"
                  f"{n_s:,} summits, {n_p:,} pits, {len(arcs):,} arcs")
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
