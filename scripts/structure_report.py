"""The structure benchmark's report: the Markdown table, the console lines and the picture.

Takes the figures ``scripts/bench_structure.py`` measures (one dict per set, as cached in its
``<set>_results.json``) and, for the picture, the lines themselves.
"""
from __future__ import annotations

import math

import numpy as np

KINDS = ("valleys", "ridges")


def fmt(x, spec="{:.3f}"):
    """A figure, or a dash where there is none."""
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else spec.format(x)


def _prf(d):
    return f"{fmt(d['precision'])} / {fmt(d['recall'])} / **{fmt(d['f1'])}**" if d else "–"


def _per_kind(n, key, spec):
    return " / ".join(fmt(n[k][key], spec) if k in n else "–" for k in KINDS)


def table(results, workflows, settings) -> str:
    """The Markdown table of a run: per set, the truth and every workflow; then where the
    truth's contours show no valley. ``settings``: V_MIN, V_ARMS, FAR_BUFFERS, JOIN_CELLS and
    the commands' folder."""
    out = ["# Structure lines against a real DEM's flow network (SPEC §18)", "",
           "Made by `scripts/bench_structure.py`, whose docstring defines every figure. Truth: GRASS",
           "`r.watershed -s -b` + `r.stream.extract` on the real DEM (valleys) and on max − z (ridges) at",
           "the threshold area A = (8 s)², s the contour spacing, clipped to the contours' convex hull; the",
           "workflows: the same routing on `terrain-dem --cap 0` (plain TIN) and on `terrain-dem` (our DEM)",
           "on the truth's grid; our structure lines: `terrain-skeleton --min-area A`. Per network:",
           "precision / recall / F1 within B = max(2 cells, s) of the truth; components (lines within",
           f"{100 * settings['JOIN_CELLS']:g} % of a cell joined) with the largest one's share of the length;",
           "length; time in seconds (the workflows: DEM plus routing; the truth: the routing alone) and",
           f"against the TIN workflow of the same run. The commands: the code of {settings['bin']}; a row",
           "marked † comes from an earlier run of the same truth (the code it ran named), its time from",
           "that run (against the TIN row only where both come from one run).", ""]
    out += ["| set | network | valleys P / R / F1 | ridges P / R / F1 | components valleys / ridges "
            "(largest's share) | length km valleys / ridges | time s (× TIN) |",
            "|---|---|---|---|---|---|---|"]
    for r in results:
        head = (f"**{r['name']}**: {r['cell']:.4g} m cells, {r['interval']:g} m contours; s = {r['spacing']:.1f} m, "
                f"A = {r['area'] / 1e6:.3g} km² ({r['threshold_cells']:.0f} cells), B = {r['buffer']:.1f} m")
        t = r["truth"]
        tin_row = r["networks"].get(workflows["tin"], {})
        tin = tin_row.get("time")
        out.append(f"| {head} | truth | – | – | {_components(t)} | {_lengths(t)} | {fmt(t['time'], '{:.1f}')} |")
        for label, n in r["networks"].items():
            if "note" in n:
                out.append(f"| | {label} | {n['note']} | | | | |")
                continue
            same_run = n.get("earlier", False) == tin_row.get("earlier", False)
            ratio = f" ({n['time'] / tin:.2f}×)" if tin and same_run else ""
            if n.get("earlier"):
                label = f"{label} † ({n.get('code', 'code not recorded')})"
            out.append(f"| | {label} | {_prf(n.get('valleys'))} | {_prf(n.get('ridges'))} | {_components(n)} | "
                       f"{_lengths(n)} | {n['time']:.1f}{ratio} |")
    arms = ", ".join(f"{a:g}" for a in settings["V_ARMS"])
    out += ["", "## Where the contours show no valley", "",
            "Share of the truth's length where the contours show no valley (for ridges, no spur): its two",
            f"nearest crossings with a contour both have a V-ness below {settings['V_MIN']:g} over arms of {arms} B",
            f"along the contour, or no crossing lies within {settings['FAR_BUFFERS']:g} B (that part in brackets);",
            "and for each network, the share of the truth it misses (not within B) and how much of that",
            "lies where the contours show no valley.", "",
            "| set | truth valleys / ridges | " + " | ".join(f"missed by {w}" for w in workflows.values()) + " |",
            "|---|---|" + "---|" * len(workflows)]
    out += _kind_rows(results, workflows, " / ",
                      lambda n: f"{fmt(100 * n['missed'], '{:.1f}')} % "
                                f"({fmt(100 * n['missed_no_valley'], '{:.0f}')} % of it)",
                      lambda t: f"{fmt(100 * t['no_valley'], '{:.1f}')} % ({fmt(100 * t['far'], '{:.1f}')} %)")
    out += ["", "## Where the truth runs straight", "",
            "Share of the truth's length on straight runs of the grid router (a step of a run of",
            f"steps of one direction at least {settings.get('STRAIGHT_CELLS', 8):g} cells long: the router's line "
            "down a",
            "plane); and each network's recall there / on the rest of the truth (valleys; ridges). A",
            "dash: no figure (a workflow not run, or run before this measure; no truth on straight runs).", "",
            "| set | truth on straight runs, valleys / ridges | "
            + " | ".join(f"recall of {w}" for w in workflows.values()) + " |",
            "|---|---|" + "---|" * len(workflows)]
    out += _kind_rows(results, workflows, "; ",
                      lambda n: f"{fmt(n.get('recall_straight'))} / {fmt(n.get('recall_turning'))}",
                      lambda t: f"{fmt(100 * t['straight'], '{:.1f}')} %" if "straight" in t else "–")
    return "\n".join(out) + "\n"


def _components(n):
    return " / ".join(f"{n[k]['components']} ({fmt(n[k]['largest'], '{:.2f}')})" if k in n else "–" for k in KINDS)


def _lengths(n):
    return " / ".join(f"{n[k]['length'] / 1e3:.1f}" if k in n else "–" for k in KINDS)


def console(r) -> str:
    """A few lines on one set for the terminal."""
    t = r["truth"]
    lines = [f"{r['name']}: {r['vertices']} contour vertices on {r['levels']} levels, s = {r['spacing']:.1f} m, "
             f"A = {r['area']:.0f} m² ({r['threshold_cells']:.1f} cells), B = {r['buffer']:.1f} m",
             f"  {'truth':26s} components {_per_kind(t, 'components', '{}')}, length {_lengths(t)} km, "
             f"no valley in the contours {_per_kind(t, 'no_valley', '{:.3f}')}"]
    for label, n in r["networks"].items():
        if "note" in n:
            lines.append(f"  {label:26s} {n['note']}")
        else:
            lines.append(f"  {label:26s} F1 {_per_kind(n, 'f1', '{:.3f}')}, components "
                         f"{_per_kind(n, 'components', '{}')}, {n['time']:.1f} s")
    return "\n".join(lines)


def _hillshade(z, cell):
    gy, gx = np.gradient(np.where(np.isfinite(z), z, np.nanmean(z)), cell)
    az, alt = math.radians(315), math.radians(45)
    slope, aspect = np.arctan(np.hypot(gx, gy)), np.arctan2(-gx, gy)
    shade = np.sin(alt) * np.cos(slope) + np.cos(alt) * np.sin(slope) * np.cos(az - aspect)
    return np.ma.masked_invalid(np.where(np.isfinite(z), shade, np.nan))


def _window(extent, xy, weight, aspect, width=None):
    """A window ``width`` wide (default: a third of the extent) where ``weight`` at points
    ``xy`` is largest."""
    x0, x1, y0, y1 = extent
    w = min(width, x1 - x0) if width else (x1 - x0) / 3
    h = min(w * aspect, y1 - y0)
    if not len(xy) or weight.sum() <= 0:
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    else:
        # the densest of windows on a grid of a quarter window
        gx = np.arange(x0, x1 - w + 1e-9, w / 4) if x1 - x0 > w else np.array([x0])
        gy = np.arange(y0, y1 - h + 1e-9, h / 4) if y1 - y0 > h else np.array([y0])
        best, cx, cy = -1.0, 0.0, 0.0
        for wx in gx:         # a few dozen windows
            inx = (xy[:, 0] >= wx) & (xy[:, 0] < wx + w)
            for wy in gy:
                got = weight[inx & (xy[:, 1] >= wy) & (xy[:, 1] < wy + h)].sum()
                if got > best:
                    best, cx, cy = got, wx + w / 2, wy + h / 2
    return cx - w / 2, cx + w / 2, cy - h / 2, cy + h / 2


def picture(r, drawn, grid, path, workflows):
    """For one set, over a hillshade of the real DEM, in the window where the TIN workflow
    misses most of the truth's valleys: the truth, each workflow's network, and the truth's
    valleys coloured by whether the contours (drawn) show a valley there."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import shapely
    from matplotlib.collections import LineCollection
    truth, samples = drawn["truth"], drawn["samples"]
    t = grid.transform
    z = grid.z
    extent = (t.c, t.c + t.a * z.shape[1], t.f + t.e * z.shape[0], t.f)
    s = samples["valleys"]
    tin_missed = drawn["missed"].get(workflows["tin"], {}).get("valleys")
    weight = s["length"] * (tin_missed if tin_missed is not None else 1.0)
    win = _window(extent, s["xy"], weight, 0.75)
    shade = _hillshade(z, grid.cell)

    def segs(lines):
        box = shapely.box(win[0], win[2], win[1], win[3])
        return [shapely.get_coordinates(g) for g in shapely.intersection(lines, box) if not g.is_empty]

    panels = [("truth: GRASS on the real DEM", truth.lines)]
    for label, n in r["networks"].items():
        if label in drawn["lines"]:
            panels.append((f"{label}: F1 {_per_kind(n, 'f1', '{:.3f}')}", drawn["lines"][label]))
    panels.append(("truth valleys where the contours show no valley (red) or a V (blue)", None))
    ncol = 2
    nrow = math.ceil(len(panels) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(9, 3.6 * nrow), squeeze=False)
    for ax, (title, lines) in zip(axes.flat, panels):
        ax.imshow(shade, extent=extent, cmap="gray", vmin=-0.3, vmax=1.1, interpolation="bilinear")
        if lines is not None:
            ax.add_collection(LineCollection(segs(lines["ridges"]), colors="#a6611a", linewidths=0.8))
            ax.add_collection(LineCollection(segs(lines["valleys"]), colors="#0571b0", linewidths=0.9))
        else:
            ax.add_collection(LineCollection(segs(truth.contours), colors="#555555", linewidths=0.3))
            inside = ((s["xy"][:, 0] >= win[0]) & (s["xy"][:, 0] <= win[1])
                      & (s["xy"][:, 1] >= win[2]) & (s["xy"][:, 1] <= win[3]))
            nv = s["no_valley"]
            ax.scatter(*s["xy"][inside & ~nv].T, s=0.4, c="#0571b0", linewidths=0)
            ax.scatter(*s["xy"][inside & nv].T, s=1.2, c="#ca0020", linewidths=0)
        ax.set_title(title, fontsize=8)
        ax.set_xlim(win[0], win[1])
        ax.set_ylim(win[2], win[3])
        ax.set_xticks([])
        ax.set_yticks([])
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.suptitle(f"{r['name']}: valleys (blue) and ridges (brown) at A = {r['area'] / 1e6:.3g} km², "
                 f"B = {r['buffer']:.0f} m; a {(win[1] - win[0]) / 1e3:.1f} × {(win[3] - win[2]) / 1e3:.1f} km window",
                 fontsize=9)
    fig.tight_layout()
    _save_small(fig, path)
    plt.close(fig)


def straight_picture(r, drawn, grid, path, workflows, straight_length, width):
    """For one set, the truth's straight runs (steps of one direction ``straight_length`` long
    or more: a grid router's line down a plane) against the TIN workflow's lines and ours, in
    two windows ``width`` metres wide: where our lines miss most of those runs near a contour
    (a plain slope), and where they miss most of them with no contour near (a flat). Each
    row: the truth, the TIN workflow's network and ours over the contours and a faint
    hillshade, the truth's straight runs a pink band in each panel."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import shapely
    from matplotlib.collections import LineCollection
    from structure_scores import straight_steps
    truth, samples = drawn["truth"], drawn["samples"]
    ours, tin = workflows["lines"], workflows["tin"]
    t = grid.transform
    z = grid.z
    extent = (t.c, t.c + t.a * z.shape[1], t.f + t.e * z.shape[0], t.f)
    shade = _hillshade(z, grid.cell)
    xy = np.concatenate([samples[k]["xy"] for k in KINDS])
    missed = drawn["missed"].get(ours, {})
    steps = [straight_steps(truth.lines[k], straight_length) for k in KINDS]
    t_truth = r["truth"]
    share = " / ".join(f"{100 * t_truth[k]['straight']:.0f} %" for k in KINDS)
    panels = [(f"truth (GRASS on the real DEM); straight runs:\n{share} of its valleys' / ridges' length",
               truth.lines)]
    for label in (tin, ours):
        n = r["networks"].get(label)
        if n is None or label not in drawn["lines"]:
            continue
        rec = "; ".join(f"{fmt(n[k].get('recall_straight'), '{:.2f}')} / {fmt(n[k].get('recall_turning'), '{:.2f}')}"
                        for k in KINDS if k in n)
        panels.append((f"{label}; recall on straight runs / elsewhere\n(valleys; ridges, whole set): {rec}",
                       drawn["lines"][label]))
    rows = [("on a plain slope", False), ("on a flat, no contour within 4 B", True)]
    fig, axes = plt.subplots(len(rows), len(panels), figsize=(4.2 * len(panels), 4.5 * len(rows)), squeeze=False)
    for row, (where, flat) in zip(axes, rows):
        weight = np.concatenate([samples[k]["length"] * samples[k]["straight"]
                                 * (samples[k]["far"] if flat else ~samples[k]["far"])
                                 * (missed[k] if k in missed else 1.0) for k in KINDS])
        win = _window(extent, xy, weight, 1.0, width)
        box = shapely.box(win[0], win[2], win[1], win[3])

        def segs(lines, box=box):
            return [shapely.get_coordinates(g) for g in shapely.intersection(lines, box) if not g.is_empty]

        runs = []
        for a, b, straight in steps:
            if len(a):
                keep = straight & shapely.intersects(shapely.linestrings(np.stack([a, b], axis=1)), box)
                runs += [np.stack([p, q]) for p, q in zip(a[keep], b[keep])]
        for col, (ax, (title, lines)) in enumerate(zip(row, panels)):
            ax.imshow(shade, extent=extent, cmap="gray", vmin=-2.5, vmax=1.1, interpolation="bilinear")
            ax.add_collection(LineCollection(segs(truth.contours), colors="#555555", linewidths=0.35))
            ax.add_collection(LineCollection(runs, colors="#e7298a", linewidths=5.0, alpha=0.35, capstyle="butt"))
            ax.add_collection(LineCollection(segs(lines["ridges"]), colors="#a6611a", linewidths=1.3))
            ax.add_collection(LineCollection(segs(lines["valleys"]), colors="#0571b0", linewidths=1.3))
            ax.set_title(title, fontsize=8.5)
            if col == 0:
                ax.set_ylabel(f"{where}\n({win[1] - win[0]:.0f} m square)", fontsize=9)
            ax.set_xlim(win[0], win[1])
            ax.set_ylim(win[2], win[3])
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
    fig.suptitle(f"{r['name']}: {r['interval']:g} m contours (grey), valleys (blue), ridges (brown); the truth's "
                 f"straight runs, steps of one direction {straight_length:.0f} m or longer (pink band)", fontsize=9.5)
    fig.tight_layout()
    _save_small(fig, path)
    plt.close(fig)


def _save_small(fig, path, colors=128):
    """Save a figure as a palette PNG (a hillshade in full colour makes a large file)."""
    import io

    from PIL import Image
    buf = io.BytesIO()
    fig.savefig(buf, dpi=100, format="png")
    buf.seek(0)
    Image.open(buf).convert("RGB").quantize(colors=colors, method=Image.Quantize.FASTOCTREE).save(path, optimize=True)


def _kind_rows(results, workflows, sep, network_cell, truth_cell) -> list:
    """One table row per set: the truth's figure per kind (valleys / ridges) by ``truth_cell``,
    then each workflow's per kind by ``network_cell`` joined by ``sep`` (a dash where the
    workflow or the kind has no figure)."""
    rows = []
    for r in results:
        t = r["truth"]
        cells = ["–" if not (n := r["networks"].get(label)) or "note" in n else sep.join(
            network_cell(n[k]) if k in n else "–" for k in KINDS) for label in workflows.values()]
        rows.append(f"| {r['name']} | " + " / ".join(truth_cell(t.get(k, {})) for k in KINDS)
                    + " | " + " | ".join(cells) + " |")
    return rows
