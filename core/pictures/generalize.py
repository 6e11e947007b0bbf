"""A picture of Li–Openshaw generalization with topology safety, at two target scales.

``python -m terrain_skeleton.core.pictures.generalize CONTOURS -o PICTURE.png
[--elevation-field FIELD] [--targets 50000 100000]``

Each panel: the original contours (grey), the generalized ones (black), the places where
topology safety changed the result (red circles: stretches that left their region and were
refined) and where plain Li–Openshaw makes contours cross (orange crosses); a zoom on a place
where plain Li–Openshaw crosses (else the most refinements) beside the whole map.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np


def _run(path, field, target):
    from .. import io
    from ..generalize.level import generalize_levels
    from ..generalize.params import GeneralizeParams
    from ..levels import build_layers, extent_of

    c = io.read_contours(path, elevation_field=field, log=lambda s: None)
    layers, origin = build_layers(c.xy, c.offsets, c.closed, c.elevation, c.contour_id, c.part_index)
    _, tol, _ = extent_of(layers)
    safe = list(generalize_levels(layers, GeneralizeParams(target_scale=target), tol))
    plain = list(generalize_levels(layers, GeneralizeParams(target_scale=target, topology=False), tol))
    return layers, safe, plain, GeneralizeParams(target_scale=target).radius


def _parts(xy, offsets, closed):
    out = []
    for k in range(len(closed)):
        p = xy[offsets[k]:offsets[k + 1]]
        out.append(np.vstack([p, p[:1]]) if closed[k] else p)
    return out


def _crossings(levels):
    """Points where lines of one level or adjacent levels cross (shapely)."""
    import shapely
    parts, part_level = [], []
    for r in levels:
        for p in _parts(r.xy, r.offsets, r.closed):
            parts.append(shapely.linestrings(p))
            part_level.append(r.index)
    lines = np.asarray(parts, dtype=object)
    lev = np.asarray(part_level)
    a, b = shapely.STRtree(lines).query(lines, predicate="intersects")
    keep = (a < b) & (np.abs(lev[a] - lev[b]) <= 1)
    pts = shapely.intersection(lines[a[keep]], lines[b[keep]])
    coords = shapely.get_coordinates(pts)
    return coords if len(coords) else np.zeros((0, 2))


def render(path: str, png: str, field: str | None = None, targets=(50_000, 100_000)) -> dict:
    """Draw the picture; returns per target the counts shown."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    fig, axes = plt.subplots(len(targets), 2, figsize=(13, 6.2 * len(targets)),
                             gridspec_kw={"width_ratios": [1.25, 1]})
    axes = np.atleast_2d(axes)
    facts = {}
    for row, target in enumerate(targets):
        layers, safe, plain, svo = _run(path, field, target)
        orig = [p for lay in layers for p in _parts(lay.xy, lay.offsets, lay.closed)]
        gen = [p for r in safe for p in _parts(r.xy, r.offsets, r.closed)]
        refined = np.concatenate([r.refined_xy for r in safe]) if safe else np.zeros((0, 2))
        cross = _crossings(plain)
        left = _crossings(safe)
        vin = sum(r.report.vertices_in for r in safe)
        vout = sum(r.report.vertices_out for r in safe)
        facts[target] = dict(svo=svo, vertices_in=vin, vertices_out=vout, refined=len(refined),
                             plain_crossings=len(cross), crossings=len(left))
        # the zoom: where plain Li–Openshaw crosses, else the densest cluster of refinements
        allxy = np.concatenate(orig)
        span = float(np.hypot(*(allxy.max(axis=0) - allxy.min(axis=0))))
        half = min(12 * svo, 0.1 * span)
        if len(cross):
            centre = cross[0]
        elif len(refined):
            from scipy.spatial import cKDTree
            counts = np.array([len(n) for n in cKDTree(refined).query_ball_point(refined, half / 2)])
            centre = refined[int(np.argmax(counts))]
        else:
            centre = allxy.mean(axis=0)
        for col, ax in enumerate(axes[row]):
            ax.add_collection(LineCollection(orig, colors="#b0b0b0", linewidths=1.6 if col else 0.8))
            ax.add_collection(LineCollection(gen, colors="black", linewidths=1.0 if col else 0.5))
            if len(cross):
                ax.plot(cross[:, 0], cross[:, 1], "x", color="#ff7f0e", ms=7 if col else 4, mew=1.5,
                        label=f"plain Li–Openshaw crossings ({len(cross)})")
            if len(refined):
                ax.plot(refined[:, 0], refined[:, 1], "o", mfc="none", mec="#d62728", ms=9 if col else 4,
                        label=f"refined by topology safety ({len(refined)})")
            ax.set_aspect("equal")
            if col:
                ax.set_xlim(centre[0] - half, centre[0] + half)
                ax.set_ylim(centre[1] - half, centre[1] + half)
                ax.set_title(f"zoom ({2 * half:.0f} m across)")
            else:
                ax.autoscale_view()
                ax.set_title(f"1:{target:,.0f}  SVO {svo:g} m: {vin} -> {vout} vertices "
                             f"({100 * (1 - vout / vin):.0f} % fewer), {len(left)} crossings")
                ax.legend(loc="lower left", fontsize=8)
            ax.set_xticks([])
            ax.set_yticks([])
    fig.suptitle("Li–Openshaw generalization kept inside each contour's region "
                 "(grey original, black generalized)")
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return facts


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="terrain_skeleton.core.pictures.generalize", description=__doc__.splitlines()[0])
    p.add_argument("input")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--elevation-field")
    p.add_argument("--targets", type=float, nargs="+", default=[50_000, 100_000])
    args = p.parse_args(argv)
    facts = render(args.input, args.output, args.elevation_field, args.targets)
    for target, f in facts.items():
        print(f"1:{target:g}: SVO {f['svo']:g}, {f['vertices_in']} -> {f['vertices_out']} vertices, "
              f"{f['refined']} stretches refined, crossings {f['crossings']} (plain Li–Openshaw: "
              f"{f['plain_crossings']})", file=sys.stderr)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
