#!/usr/bin/python3
"""Plots of flexdem run folders (matplotlib). Several folders: curves overlaid, fields side by side.

usage: plot_run.py RUN_DIR [RUN_DIR ...] [--out DIR] [--strains 0,5,10]

PNGs go to RUN_DIR/plots/ of the first folder (or --out DIR):
  stress_strain.png        q and volumetric strain vs axial strain (Figs. 18, 21, 23)
  confining_pressure.png   mean lateral pressure sigma3 vs axial strain
  coordination.png         coordination number vs axial strain
  pressure_profile.png     pressure on each boundary piece along the height, first and last record (Figs. 13-14)
  piece_pressure.png       pressure of every boundary piece and their mean vs axial strain, one panel per run
  piece_pressure_std.png   mean and standard deviation across pieces vs axial strain (Table 2 over the whole test)
  boundary_shape.png       the lateral boundary at chosen strains, one panel per run (Figs. 15-16)
  boundary_final.png       the lateral boundary at the end of every run, overlaid
  rotation.png             particle rotation during shearing at the end (Figs. 20, 24; 3D: |y| < d50, about y)
  displacement.png         particle displacement during shearing at the end (Fig. 22)

The field plots read the VTK snapshots (vtk/*.pvd, ASCII .vtp); rotation and displacement are taken
relative to the first snapshot (the start of shearing), particle by particle (matched by id).
"""
import argparse
import csv
import json
import math
import os
import sys
import xml.etree.ElementTree as ET

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import EllipseCollection, LineCollection  # noqa: E402

DPI = 120


# ---- reading ---------------------------------------------------------------------------------------

def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def summary_of(run):
    try:
        with open(os.path.join(run, "summary.json")) as f:
            return json.load(f)
    except (OSError, ValueError):
        return {}


def label_of(run):
    s = summary_of(run)
    name = os.path.basename(os.path.normpath(run))
    try:
        extra = f" N_l={s['layers']}" if s["boundary"] != "rigid" else ""
        return f"{name}: {s['boundary']}{extra}, {s['sigma3_target'] / 1e3:.0f} kPa"
    except (KeyError, TypeError):
        return name


def dimension_of(run):
    s = summary_of(run)
    if "dimension" in s:
        return int(s["dimension"])
    try:
        with open(os.path.join(run, "config.toml")) as f:
            for line in f:
                if line.strip().startswith("dimension"):
                    return int(line.split("=")[1])
    except (OSError, ValueError, IndexError):
        pass
    return 2


def shear_rows(run):
    return [r for r in read_csv(os.path.join(run, "series.csv")) if r["stage"] == "shear"]


def read_vtp(path):
    """An ASCII VTK PolyData file: points, point and cell arrays, cells (lists of point indices)."""
    piece = ET.parse(path).getroot().find("PolyData/Piece")

    def array(node):
        ncomp = int(node.get("NumberOfComponents", "1"))
        values = np.array((node.text or "").split(), dtype=float)
        return values.reshape(-1, ncomp) if ncomp > 1 else values

    out = {"point": {}, "cell": {}, "cells": []}
    pts = piece.find("Points/DataArray")
    out["points"] = array(pts).reshape(-1, 3) if pts is not None else np.zeros((0, 3))
    for kind, tag in (("point", "PointData"), ("cell", "CellData")):
        block = piece.find(tag)
        if block is not None:
            for a in block.findall("DataArray"):
                out[kind][a.get("Name")] = array(a)
    for tag in ("Verts", "Lines", "Polys"):
        block = piece.find(tag)
        if block is None:
            continue
        arrays = {a.get("Name"): a for a in block.findall("DataArray")}
        conn = np.array((arrays["connectivity"].text or "").split(), dtype=int)
        offs = np.array((arrays["offsets"].text or "").split(), dtype=int)
        start = 0
        for end in offs:
            out["cells"].append(conn[start:end])
            start = end
    return out


def snapshots(run, series):
    """[(axial strain, time, path)] of one series ("particles" or "walls"), by time, one per time."""
    pvd = os.path.join(run, "vtk", f"{series}.pvd")
    if not os.path.exists(pvd):
        return []
    rows = shear_rows(run)
    t = np.array([float(r["time"]) for r in rows])
    e = np.array([float(r["axial_strain"]) for r in rows])
    by_time = {}
    for ds in ET.parse(pvd).getroot().iter("DataSet"):
        by_time[float(ds.get("timestep"))] = os.path.join(run, "vtk", ds.get("file"))  # the later file wins
    out = []
    for time in sorted(by_time):
        strain = float(np.interp(time, t, e)) if len(t) else 0.0
        out.append((strain, time, by_time[time]))
    return out


def choose(snaps, strains_pct, count=5):
    """The snapshots nearest to the chosen strains [%], or `count` spread over the run."""
    if not snaps:
        return []
    if strains_pct:
        picked = [min(snaps, key=lambda s: abs(100 * s[0] - p)) for p in strains_pct]
    else:
        idx = np.unique(np.linspace(0, len(snaps) - 1, min(count, len(snaps))).round().astype(int))
        picked = [snaps[i] for i in idx]
    seen, out = set(), []
    for s in picked:
        if s[2] not in seen:
            seen.add(s[2])
            out.append(s)
    return out


# ---- boundary geometry -----------------------------------------------------------------------------

def platen_levels(w, dim):
    """(bottom, top) axial coordinate of the platens (group 0) in a walls snapshot."""
    levels = []
    for c, g in zip(w["cells"], w["cell"].get("group", [])):
        if int(g) == 0:
            levels.append(float(np.mean(w["points"][c, dim - 1])))
    return (min(levels), max(levels)) if len(levels) >= 2 else (None, None)


def chain_polylines(w):
    """2D: the lateral boundary as polylines [(x, y) arrays], one per side; rigid walls clipped to the platens."""
    groups = w["cell"].get("group", np.zeros(len(w["cells"])))
    pts = w["points"]
    y0, y1 = platen_levels(w, 2)
    lines = []
    segs = [c for c, g in zip(w["cells"], groups) if int(g) == 2]
    if segs:  # flexible chain: join segments sharing nodes into one polyline per side
        nxt = {int(c[0]): int(c[1]) for c in segs}
        starts = set(nxt) - set(nxt.values())
        for s in starts:
            chain = [s]
            while chain[-1] in nxt and len(chain) <= len(segs) + 1:
                chain.append(nxt[chain[-1]])
            lines.append(pts[chain, :2])
    for c, g in zip(w["cells"], groups):
        if int(g) == 1:  # rigid lateral wall: a vertical line of the plane, between the platens
            x = float(np.mean(pts[c, 0]))
            lo, hi = (y0, y1) if y0 is not None else (pts[c, 1].min(), pts[c, 1].max())
            lines.append(np.array([[x, lo], [x, hi]]))
    return lines


def ring_profile(run, w, snap_strain):
    """3D: (height, mean horizontal radius) of every active node ring; the rigid cylinder from series.csv."""
    groups = w["cell"].get("group", np.zeros(len(w["cells"])))
    pts = w["points"]
    tri = [c for c, g in zip(w["cells"], groups) if int(g) == 2]
    if tri:
        np_ring = int(summary_of(run).get("nodes_per_ring", 30))
        used = np.unique(np.concatenate(tri))
        rings = {}
        for i in used:
            rings.setdefault(int(i) // np_ring, []).append(int(i))
        z = np.array([pts[v, 2].mean() for _, v in sorted(rings.items())])
        r = np.array([np.hypot(pts[v, 0], pts[v, 1]).mean() for _, v in sorted(rings.items())])
        return z, r
    # rigid cylinder: radius from the enclosed volume and the height at that strain
    rows = shear_rows(run)
    e = np.array([float(x["axial_strain"]) for x in rows])
    h = np.interp(snap_strain, e, [float(x["height"]) for x in rows])
    v = np.interp(snap_strain, e, [float(x["volume"]) for x in rows])
    z0, z1 = platen_levels(w, 3)
    if z0 is None:
        z0, z1 = -0.5 * h, 0.5 * h
    return np.array([z0, z1]), np.full(2, math.sqrt(v / (math.pi * h)))


# ---- figures ---------------------------------------------------------------------------------------

def panels(n, width=3.2, height=5.0, max_cols=4):
    cols = min(n, max_cols)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(width * cols + 0.8, height * rows), squeeze=False)
    flat = axes.ravel()
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n]


def save(fig, out, name):
    fig.tight_layout()
    fig.savefig(os.path.join(out, name), dpi=DPI)
    plt.close(fig)


def stress_strain(runs, out):
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6, 7), sharex=True)
    for run in runs:
        rows = shear_rows(run)
        ea = [100 * float(r["axial_strain"]) for r in rows]
        a1.plot(ea, [float(r["q"]) / 1e3 for r in rows], label=label_of(run))
        a2.plot(ea, [100 * float(r["volumetric_strain"]) for r in rows])
    a1.set_ylabel("deviatoric stress q [kPa]")
    a2.set_ylabel("volumetric strain [%] (+ contraction)")
    a2.set_xlabel("axial strain [%]")
    a1.legend(fontsize=8)
    a1.grid(alpha=0.3)
    a2.grid(alpha=0.3)
    save(fig, out, "stress_strain.png")


def versus_strain(runs, out, column, scale, ylabel, name):
    """One series.csv column against axial strain during shearing, every run overlaid."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for run in runs:
        rows = shear_rows(run)
        ax.plot([100 * float(r["axial_strain"]) for r in rows], [scale * float(r[column]) for r in rows],
                label=label_of(run))
    ax.set_xlabel("axial strain [%]")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, out, name)


def table2_pieces(run):
    """pieces.csv rows that Table 2 uses: in 2D the right-hand side, in 3D all; pressures of pieces
    without contact are NaN."""
    rows = [p for p in read_csv(os.path.join(run, "pieces.csv")) if int(p["side"]) >= 0]
    for p in rows:
        p["p"] = float(p["pressure"]) if p.get("in_contact", "1") == "1" else float("nan")
    return rows


def pressure_profile(runs, out):
    """Pressure along the height at the first and last recorded strain (Figs. 13-14)."""
    fig, ax = plt.subplots(figsize=(5, 6))
    for run in runs:
        pieces = table2_pieces(run)
        if not pieces:
            continue
        steps = sorted({int(p["step"]) for p in pieces})
        for step in (steps[0], steps[-1]):
            sel = sorted((p for p in pieces if int(p["step"]) == step), key=lambda p: float(p["z_center"]))
            eps = 100 * float(sel[0]["axial_strain"])
            ax.plot([p["p"] / 1e3 for p in sel], [float(p["z_center"]) for p in sel], "o-", ms=3,
                    label=f"{label_of(run)} at {eps:.1f}%")
    ax.set_xlabel("pressure on boundary piece [kPa]")
    ax.set_ylabel("height [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    save(fig, out, "pressure_profile.png")


def piece_series(run):
    """(strains [%], pressures [kPa] as array steps x pieces, piece heights at the start)."""
    pieces = table2_pieces(run)
    steps = sorted({int(p["step"]) for p in pieces})
    ids = sorted({int(p["piece"]) for p in pieces})
    si = {s: k for k, s in enumerate(steps)}
    pi = {p: k for k, p in enumerate(ids)}
    strain = np.zeros(len(steps))
    pres = np.full((len(steps), len(ids)), np.nan)
    z = np.full(len(ids), np.nan)
    for p in pieces:
        k, j = si[int(p["step"])], pi[int(p["piece"])]
        strain[k] = 100 * float(p["axial_strain"])
        pres[k, j] = p["p"] / 1e3
        if np.isnan(z[j]):
            z[j] = float(p["z_center"])
    return strain, pres, z


def piece_pressure(runs, out):
    """Every piece's pressure (coloured by height) and the mean across pieces against axial strain."""
    fig, axes = panels(len(runs), width=4.5, height=3.6, max_cols=3)
    for ax, run in zip(axes, runs):
        strain, pres, z = piece_series(run)
        if pres.size == 0:
            continue
        zn = (z - np.nanmin(z)) / max(np.nanmax(z) - np.nanmin(z), 1e-300)
        cmap = plt.get_cmap("viridis")
        for j in range(pres.shape[1]):
            ax.plot(strain, pres[:, j], lw=0.6, color=cmap(zn[j]), alpha=0.8)
        with np.errstate(all="ignore"):
            ax.plot(strain, np.nanmean(pres, axis=1), color="k", lw=1.8, label="mean across pieces")
        sigma3 = summary_of(run).get("sigma3_target")
        if sigma3:
            ax.axhline(sigma3 / 1e3, color="r", ls="--", lw=0.8, label="target sigma3")
        ax.set_title(label_of(run), fontsize=8)
        ax.set_xlabel("axial strain [%]")
        ax.set_ylabel("piece pressure [kPa]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
        sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(np.nanmin(z), np.nanmax(z)))
        fig.colorbar(sm, ax=ax, label="piece height [m]", fraction=0.05, pad=0.02)
    fig.suptitle("pressure on each lateral boundary piece (2D: right-hand side; no-contact pieces left out)",
                 fontsize=9)
    save(fig, out, "piece_pressure.png")


def piece_pressure_std(runs, out):
    """Table 2 over the whole test: mean and standard deviation across pieces, every run overlaid."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6, 7), sharex=True)
    for run in runs:
        strain, pres, _ = piece_series(run)
        if pres.size == 0:
            continue
        with np.errstate(all="ignore"):
            a1.plot(strain, np.nanmean(pres, axis=1), label=label_of(run))
            a2.plot(strain, np.maximum(np.nanstd(pres, axis=1), 1e-4))
    a1.set_ylabel("mean pressure across pieces [kPa]")
    a2.set_ylabel("std across pieces [kPa]")
    a2.set_yscale("log")
    a2.set_xlabel("axial strain [%]")
    a1.legend(fontsize=8)
    a1.grid(alpha=0.3)
    a2.grid(alpha=0.3, which="both")
    save(fig, out, "piece_pressure_std.png")


def boundary_shape(runs, out, strains_pct):
    """The lateral boundary at chosen strains: 2D chain x vs y, 3D mean ring radius vs height."""
    dim = dimension_of(runs[0])
    fig, axes = panels(len(runs), width=3.0 if dim == 2 else 3.6, height=5.2)
    cmap = plt.get_cmap("plasma")
    for ax, run in zip(axes, runs):
        snaps = choose(snapshots(run, "walls"), strains_pct)
        emax = max((s[0] for s in snaps), default=1.0) or 1.0
        for strain, _, path in snaps:
            w = read_vtp(path)
            colour = cmap(0.85 * strain / emax)
            lab = f"{100 * strain:.1f}%"
            if dimension_of(run) == 2:
                for k, line in enumerate(chain_polylines(w)):
                    ax.plot(line[:, 0], line[:, 1], "-", color=colour, lw=1.2, marker="o", ms=1.5,
                            label=lab if k == 0 else None)
                y0, y1 = platen_levels(w, 2)
                if y0 is not None:
                    lines = chain_polylines(w)
                    xs = np.concatenate([ln[:, 0] for ln in lines]) if lines else np.array([-1, 1])
                    for y in (y0, y1):
                        ax.plot([xs.min(), xs.max()], [y, y], color=colour, lw=0.8, alpha=0.6)
                ax.set_aspect("equal")
                ax.set_xlabel("x [m]")
                ax.set_ylabel("y [m]")
            else:
                z, r = ring_profile(run, w, strain)
                ax.plot(r, z, "o-", color=colour, ms=2.5, lw=1.2, label=lab)
                ax.set_xlabel("mean ring radius [m]")
                ax.set_ylabel("height z [m]")
        ax.set_title(label_of(run), fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, title="axial strain", title_fontsize=7)
    save(fig, out, "boundary_shape.png")


def boundary_final(runs, out):
    """The lateral boundary at the end of every run, overlaid (2D: right-hand side, x exaggerated)."""
    fig, ax = plt.subplots(figsize=(5, 6))
    for run in runs:
        snaps = snapshots(run, "walls")
        if not snaps:
            continue
        strain, _, path = snaps[-1]
        w = read_vtp(path)
        lab = f"{label_of(run)} at {100 * strain:.1f}%"
        if dimension_of(run) == 2:
            right = [ln for ln in chain_polylines(w) if ln[:, 0].mean() > 0]
            for k, line in enumerate(right):
                ax.plot(line[:, 0], line[:, 1], "o-", ms=2, lw=1.2, label=lab if k == 0 else None,
                        color=f"C{runs.index(run) % 10}")
            ax.set_xlabel("x of the right-hand boundary [m]")
            ax.set_ylabel("y [m]")
        else:
            z, r = ring_profile(run, w, strain)
            ax.plot(r, z, "o-", ms=2.5, lw=1.2, label=lab)
            ax.set_xlabel("mean ring radius [m]")
            ax.set_ylabel("height z [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("lateral boundary at the end of shearing", fontsize=9)
    save(fig, out, "boundary_final.png")


def shear_fields(run):
    """Particles at the last snapshot, with rotation and displacement since the first (start of shear)."""
    snaps = snapshots(run, "particles")
    if not snaps:
        return None
    first, last = read_vtp(snaps[0][2]), read_vtp(snaps[-1][2])
    x = last["points"]
    rot = np.atleast_2d(last["point"]["rotation"].T).T
    ids = last["point"].get("id")
    ids0 = first["point"].get("id")
    if ids is not None and ids0 is not None and len(ids0) > 0:
        order = {int(i): k for k, i in enumerate(ids0)}
        idx = np.array([order.get(int(i), -1) for i in ids])
        ok = idx >= 0
        disp = np.zeros_like(x)
        disp[ok] = x[ok] - first["points"][idx[ok]]
        rot0 = np.atleast_2d(first["point"]["rotation"].T).T
        rot = rot.copy()
        rot[ok] = rot[ok] - rot0[idx[ok]]
    else:
        disp = last["point"].get("displacement", np.zeros_like(x))
    return {"x": x, "r": last["point"]["radius"], "rot": rot, "disp": disp, "strain": snaps[-1][0],
            "walls": read_vtp(snapshots(run, "walls")[-1][2]) if snapshots(run, "walls") else None}


def mid_plane(run, f):
    """(horizontal, axial coordinate, drawn radius, selection) of the particles drawn: 2D all (x, y),
    3D those with |y| < d50 in the x-z plane, at their cross-section radius."""
    x, r = f["x"], f["r"]
    if dimension_of(run) == 2:
        return x[:, 0], x[:, 1], r, np.ones(len(r), bool)
    d50 = float(summary_of(run).get("d50", 2 * np.median(r)))
    sel = np.abs(x[:, 1]) < d50
    rc = np.sqrt(np.maximum(r[sel] ** 2 - x[sel, 1] ** 2, (0.2 * r[sel]) ** 2))
    return x[sel, 0], x[sel, 2], rc, sel


def draw_outline(ax, run, f):
    w = f["walls"]
    if w is None:
        return
    if dimension_of(run) == 2:
        for line in chain_polylines(w):
            ax.plot(line[:, 0], line[:, 1], "k-", lw=0.8)
    else:
        z, r = ring_profile(run, w, f["strain"])
        ax.plot(r, z, "k-", lw=0.8)
        ax.plot(-r, z, "k-", lw=0.8)


def discs(ax, h, v, rc, values, cmap, vmin, vmax):
    coll = EllipseCollection(2 * rc, 2 * rc, np.zeros_like(rc), units="xy", offsets=np.column_stack([h, v]),
                             offset_transform=ax.transData, cmap=cmap, edgecolors="none")
    coll.set_array(values)
    coll.set_clim(vmin, vmax)
    ax.add_collection(coll)
    pad = rc.max() if len(rc) else 0.0
    if len(h):
        ax.set_xlim(h.min() - 2 * pad, h.max() + 2 * pad)
        ax.set_ylim(v.min() - 2 * pad, v.max() + 2 * pad)
    ax.set_aspect("equal")
    return coll


def rotation_map(runs, fields, out):
    fig, axes = panels(len(runs), width=3.4, height=4.6)
    for ax, run in zip(axes, runs):
        f = fields[run]
        if f is None:
            continue
        h, v, rc, sel = mid_plane(run, f)
        comp = 2 if dimension_of(run) == 2 else 1  # 2D spin about z; 3D about y
        values = f["rot"][sel, comp]
        lim = float(np.percentile(np.abs(values), 98)) if len(values) else 1.0
        coll = discs(ax, h, v, rc, values, "coolwarm", -lim or -1, lim or 1)
        draw_outline(ax, run, f)
        what = "rotation [rad] (+ anticlockwise)" if comp == 2 else "rotation about y [rad], |y| < d50"
        fig.colorbar(coll, ax=ax, label=what, fraction=0.06, pad=0.03)
        ax.set_title(f"{label_of(run)}\nat {100 * f['strain']:.1f}% axial strain", fontsize=8)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]" if comp == 2 else "z [m]")
    fig.suptitle("particle rotation during shearing", fontsize=9)
    save(fig, out, "rotation.png")


def displacement_field(runs, fields, out, max_arrows=600):
    fig, axes = panels(len(runs), width=3.4, height=4.6)
    for ax, run in zip(axes, runs):
        f = fields[run]
        if f is None:
            continue
        h, v, rc, sel = mid_plane(run, f)
        dh = f["disp"][sel, 0]
        dv = f["disp"][sel, 1 if dimension_of(run) == 2 else 2]
        mag = np.hypot(dh, dv)
        coll = discs(ax, h, v, rc, mag, "viridis", 0.0, float(mag.max()) if len(mag) else 1.0)
        step = max(1, len(h) // max_arrows)
        ax.quiver(h[::step] - dh[::step], v[::step] - dv[::step], dh[::step], dv[::step], angles="xy",
                  scale_units="xy", scale=1.0, width=0.003, color="k")
        draw_outline(ax, run, f)
        fig.colorbar(coll, ax=ax, label="|displacement| [m] (arrows to scale)", fraction=0.06, pad=0.03)
        ax.set_title(f"{label_of(run)}\nat {100 * f['strain']:.1f}% axial strain", fontsize=8)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]" if dimension_of(run) == 2 else "z [m] (|y| < d50)")
    fig.suptitle("particle displacement during shearing", fontsize=9)
    save(fig, out, "displacement.png")


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", help="run folders (several: overlaid)")
    ap.add_argument("--out", help="folder for the PNGs (default: RUN_DIR/plots of the first run)")
    ap.add_argument("--strains", help="axial strains [%%] of the boundary shapes, e.g. 0,5,10 (default: 5 spread)")
    args = ap.parse_args(argv)
    runs = [r for r in args.runs]
    for r in runs:
        if not os.path.exists(os.path.join(r, "series.csv")):
            sys.exit(f"plot_run.py: '{r}' is not a run folder (no series.csv)")
    out = args.out or os.path.join(runs[0], "plots")
    os.makedirs(out, exist_ok=True)
    strains = [float(s) for s in args.strains.split(",")] if args.strains else None

    failed = []

    def attempt(name, fn, *a):
        try:
            fn(*a)
        except Exception as e:  # one broken figure must not cost the others
            failed.append(name)
            print(f"plot_run.py: {name} failed: {type(e).__name__}: {e}", file=sys.stderr)

    attempt("stress_strain", stress_strain, runs, out)
    attempt("confining_pressure", versus_strain, runs, out, "sigma3", 1e-3, "confining pressure sigma3 [kPa]",
            "confining_pressure.png")
    attempt("coordination", versus_strain, runs, out, "coordination_number", 1.0, "coordination number",
            "coordination.png")
    attempt("pressure_profile", pressure_profile, runs, out)
    attempt("piece_pressure", piece_pressure, runs, out)
    attempt("piece_pressure_std", piece_pressure_std, runs, out)
    with_vtk = [r for r in runs if snapshots(r, "walls")]
    if with_vtk:
        attempt("boundary_shape", boundary_shape, with_vtk, out, strains)
        attempt("boundary_final", boundary_final, with_vtk, out)
        fields = {}
        for r in with_vtk:
            try:
                fields[r] = shear_fields(r)
            except Exception as e:
                print(f"plot_run.py: cannot read the particle snapshots of {r}: {e}", file=sys.stderr)
                fields[r] = None
        attempt("rotation", rotation_map, with_vtk, fields, out)
        attempt("displacement", displacement_field, with_vtk, fields, out)
    else:
        print("plot_run.py: no VTK snapshots (run.vtk = false): boundary and field plots skipped", file=sys.stderr)
    print(f"plots written to {out}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
