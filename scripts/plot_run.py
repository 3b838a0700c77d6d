#!/usr/bin/python3
"""Plots of flexdem run folders (matplotlib). Several folders: curves overlaid.

usage: plot_run.py RUN_DIR [RUN_DIR ...]   -> RUN_DIR/plots/*.png (first folder)
"""
import csv
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return rows


def label_of(run):
    try:
        with open(os.path.join(run, "summary.json")) as f:
            s = json.load(f)
        extra = f" N_l={s['layers']}" if s["boundary"] != "rigid" else ""
        return f"{os.path.basename(os.path.normpath(run))}: {s['boundary']}{extra}, {s['sigma3_target']/1e3:.0f} kPa"
    except (OSError, KeyError, ValueError):
        return os.path.basename(os.path.normpath(run))


def shear_rows(run):
    return [r for r in read_csv(os.path.join(run, "series.csv")) if r["stage"] == "shear"]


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
    fig.tight_layout()
    fig.savefig(os.path.join(out, name), dpi=120)
    plt.close(fig)


def main(runs):
    out = os.path.join(runs[0], "plots")
    os.makedirs(out, exist_ok=True)
    col = lambda rows, k, s=1.0: [float(r[k]) * s for r in rows]  # noqa: E731

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6, 7), sharex=True)
    for run in runs:
        rows = shear_rows(run)
        ea = col(rows, "axial_strain", 100)
        a1.plot(ea, col(rows, "q", 1e-3), label=label_of(run))
        a2.plot(ea, col(rows, "volumetric_strain", 100))
    a1.set_ylabel("deviatoric stress q [kPa]")
    a2.set_ylabel("volumetric strain [%] (+ contraction)")
    a2.set_xlabel("axial strain [%]")
    a1.legend(fontsize=8)
    a1.grid(alpha=0.3)
    a2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "stress_strain.png"), dpi=120)
    plt.close(fig)

    versus_strain(runs, out, "sigma3", 1e-3, "confining pressure sigma3 [kPa]", "confining_pressure.png")
    versus_strain(runs, out, "coordination_number", 1.0, "coordination number", "coordination.png")

    # pressure profile along the height at the first and last recorded strain (Figs. 13-14)
    fig, ax = plt.subplots(figsize=(5, 6))
    for run in runs:
        pieces = [p for p in read_csv(os.path.join(run, "pieces.csv")) if int(p["side"]) >= 0]
        if not pieces:
            continue
        steps = sorted({int(p["step"]) for p in pieces})
        for step in (steps[0], steps[-1]):
            sel = sorted((p for p in pieces if int(p["step"]) == step), key=lambda p: float(p["z_center"]))
            eps = 100 * float(sel[0]["axial_strain"])
            ax.plot([float(p["pressure"]) / 1e3 for p in sel], [float(p["z_center"]) for p in sel], "o-",
                    ms=3, label=f"{label_of(run)} at {eps:.1f}%")
    ax.set_xlabel("pressure on boundary piece [kPa]")
    ax.set_ylabel("height [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "pressure_profile.png"), dpi=120)
    plt.close(fig)
    print(f"plots written to {out}")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
