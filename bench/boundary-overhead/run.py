#!/usr/bin/python3
"""Cost per step of the flexible boundary against the rigid one, on the paper presets.

    bench/boundary-overhead/run.py [--flexdem build/release/flexdem] [--dims 2,3] [--strain 0.004]
                                   [--reps 2] [--specimen-2d CSV] [--specimen-3d CSV] [--preset paper|small]
                                   [--window A:B --work DIR | --segments K]

Each case is a `flexdem run` of the preset (configs/biaxial-<preset>.toml, configs/triaxial-<preset>.toml)
from the same consolidated specimen (`specimen.file`; without one, a first rigid run makes it),
sheared to --strain; the measure is the run's own `seconds_per_10k_steps` (summary.json), the wall
time of the shear stage only (consolidation and the re-equilibration after the replacement are not
in it). Cases alternate (rigid, flexible N_l = 5, 10, 15, 20, rigid, ...; 3D: rigid cylinder, WRA,
WSA at N_l = 20). The summary gives, as ratios to the rigid boundary of the same run: the medians,
the fastest reps, and the steady measure: the shear step in units of the run's own particle-pair
time (`pair_seconds_per_10k_steps`: the pair rows of the force passes, timed in the same steps).
The pairs are the same work in every case (one specimen, one law), so that ratio is what the
boundary costs, free of the machine's drift between runs (on this VM runs of one case differed by
up to 40%, in two clusters of speed). Of it, the particle-wall contacts are shown apart
(`wall_row_seconds_per_10k_steps`, in the same units): where a mesh's extra cost goes.
Results: bench/results/boundary-overhead-<stamp>.csv. No VTK, no plots, no checkpoints.

--window A:B times only the shear from axial strain A to B (late in the shear, where a membrane
has deformed: 0.08:0.09 is about 15,000 steps of the 3D preset, half a minute a case): each case
is first sheared to A once and stopped there with a checkpoint (run.stop_after_steps; the
checkpoint waits for the next list rebuild, so the window starts a little past A; kept in
--work: a later call with the same --work and A starts from it), then every rep resumes a copy of
that folder to B. The window's measures are the resumed run's own profile (log.txt): its step
time (the stages' sum), its pair and particle-wall seconds, over its steps.

--segments K shears every case to --strain in K parts, the cases taking turns part by part (rigid,
WRA, WSA; then WRA, WSA, rigid; ...): each part ends at the first list rebuild past k/K of the
strain with a checkpoint, and the next resumes it. The trajectory is the one of a run without
parts, a resumed run adds its time to its checkpoint's, and the measures are those of the whole
shear; but a drift of the machine's speed slower than a part (on this VM, the speed changes by
several percent from one ten minutes to the next) falls on every case alike, so that the raw step
times compare too. A change faster than a part still shows in them (two 3D runs: WRA +6.0% and
+3.6% raw, +4.2% and +4.5% per pair time), so the pair-time unit stays the steadier measure,
although it takes the pairs as the same work in every case (a membrane's specimen has 0.5-1% fewer
contacts than the rigid cylinder's).
"""
import argparse
import csv
import datetime
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def cases(dim):
    if dim == 2:
        return [("rigid", {"test.boundary": "rigid"})] + \
            [(f"flexible N_l={n}", {"test.boundary": "flexible", "test.layers": n}) for n in (5, 10, 15, 20)]
    return [("rigid", {"test.boundary": "rigid"}), ("wra N_l=20", {"test.boundary": "wra", "test.layers": 20}),
            ("wsa N_l=20", {"test.boundary": "wsa", "test.layers": 20})]


def case_tag(dim, name):
    """A case's name in folder names: 3d-wra_N_l20."""
    return f"{dim}d-{name.replace(' ', '_').replace('=', '')}"


def flexdem(exe, args, settings, threads, why="failed"):
    """`flexdem ARGS -q --no-plot --set k=v ...` (exits on an error)."""
    cmd = [str(exe)] + [str(a) for a in args] + ["-q", "--no-plot"]
    for k, v in settings.items():  # TOML values: strings quoted, booleans lower case
        text = json.dumps(v) if isinstance(v, (str, bool)) else str(v)
        cmd += ["--set", f"{k}={text}"]
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), OMP_WAIT_POLICY="passive")
    p = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{why}: {' '.join(cmd)}\n{p.stderr[-3000:]}")


def flexdem_run(exe, config, out, settings, threads):
    flexdem(exe, ["run", config, "-o", out], settings, threads)
    return json.loads((out / "summary.json").read_text())


def flexdem_resume(exe, folder, strain, threads):
    """Resumes a stopped run's folder to `strain`: its own profile (the window's), as a summary."""
    flexdem(exe, ["resume", folder], {"test.target_strain": strain}, threads)
    log = (folder / "log.txt").read_text()
    at = re.search(r"resumed at step (\d+) \(axial strain ([0-9.e-]+)\)", log)
    first = int(at.group(1))
    stages = [float(v) for v in re.findall(r"^profile: \w+ +([0-9.]+) s$", log, re.M)]
    pairs, walls = (float(v) for v in re.search(r"particle pairs ([0-9.]+) s, particle-wall ([0-9.]+) s", log).groups())
    s = json.loads((folder / "summary.json").read_text())
    steps = s["steps"] - first
    if steps <= 0:
        sys.exit(f"{folder}: its checkpoint is at axial strain {at.group(2)}, not below {strain}: widen the window")
    per_10k = 1e4 / steps
    return dict(s, seconds_per_10k_steps=sum(stages) * per_10k, pair_seconds_per_10k_steps=pairs * per_10k,
                wall_row_seconds_per_10k_steps=walls * per_10k, shear_steps=steps)


def shear_steps(exe, config, work, name, settings, threads):
    """The step at which the case's shear reaches a strain, as a function of it (a probe run finds
    where the shear starts)."""
    if (work / f"probe-{name}").exists():
        shutil.rmtree(work / f"probe-{name}")
    probe = flexdem_run(exe, config, work / f"probe-{name}", dict(settings, **{"test.target_strain": 1e-5}), threads)
    before = probe["steps"] - probe["shear_steps"]  # consolidation and re-equilibration
    return lambda strain: before + int(strain / (probe["strain_rate"] * probe["dt"])) + 1


def segmented(exe, config, work, dim, rep, case_settings, strain, segments, threads):
    """Every case of `dim` sheared to `strain` in `segments` parts, the cases taking turns part by
    part (in an order rotated each part and each rep): each case's summary, its times summed over
    its parts (a resumed run adds its own to its checkpoint's), so that a drift of the machine's
    speed longer than a part falls on every case alike. A part ends at the first list rebuild past
    its strain, with a checkpoint (run.stop_after_steps): the trajectory is the run's without
    parts, and the time of writing and reading the checkpoints is not in the shear's."""
    names = [name for name, _ in cases(dim)]
    plan = {}
    for name in names:
        tag = case_tag(dim, name)
        case = case_settings(name)
        step_at = shear_steps(exe, config, work, tag, case, threads)
        stops = [step_at(strain * (k + 1) / segments) for k in range(segments - 1)]
        out = work / f"{tag}-{rep}"
        if out.exists():
            shutil.rmtree(out)
        plan[name] = (case, out, stops)
    for k in range(segments):
        turn = (k + rep) % len(names)
        for name in names[turn:] + names[:turn]:
            case, out, stops = plan[name]
            stop = {"run.stop_after_steps": stops[k] if k < segments - 1 else 0}
            if k == 0:
                flexdem(exe, ["run", config, "-o", out], dict(case, **stop), threads)
            else:
                flexdem(exe, ["resume", out], stop, threads)
            if k < segments - 1 and not (out / "checkpoint.bin").exists():
                sys.exit(f"{out}: part {k + 1} stopped without a checkpoint")
    return {name: json.loads((plan[name][1] / "summary.json").read_text()) for name in names}


def stopped_at(exe, config, work, name, settings, strain, threads):
    """The folder of the case stopped with a checkpoint just past `strain` (made once in `work`)."""
    folder = work / f"stopped-{name}-{strain}"
    if (folder / "checkpoint.bin").exists():
        return folder
    if folder.exists():
        shutil.rmtree(folder)
    if (work / f"probe-{name}").exists():
        shutil.rmtree(work / f"probe-{name}")
    stop = shear_steps(exe, config, work, name, settings, threads)(strain)
    flexdem(exe, ["run", config, "-o", folder], dict(settings, **{"test.target_strain": 0.5, "run.stop_after_steps": stop}),
            threads, why=f"failed to stop at strain {strain}")
    if not (folder / "checkpoint.bin").exists():
        sys.exit(f"{folder}: stopped without a checkpoint")
    return folder


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--flexdem", default=str(ROOT / "build" / "release" / "flexdem"))
    ap.add_argument("--dims", default="2,3")
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--strain", type=float, default=0.004, help="axial strain of the timed shear")
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1,
                    help="OpenMP threads (1: the least sensitive to other jobs on a shared machine)")
    ap.add_argument("--specimen-2d", default="")
    ap.add_argument("--specimen-3d", default="")
    ap.add_argument("--results", default=str(ROOT / "bench" / "results"))
    ap.add_argument("--work", default="", help="run folders (default: a temporary folder)")
    ap.add_argument("--window", default="", help="A:B, the shear from axial strain A to B only (see above)")
    ap.add_argument("--segments", type=int, default=1,
                    help="the shear of every case in this many parts, the cases taking turns part by part (see above)")
    args = ap.parse_args()
    window = tuple(float(v) for v in args.window.split(":")) if args.window else None
    if window and not args.work:
        sys.exit("--window needs --work (the stopped runs are kept there)")
    if window and args.segments > 1:
        sys.exit("--segments is for the whole shear, not a --window")
    exe = Path(args.flexdem).resolve()
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="boundary-overhead-"))
    results = Path(args.results)
    results.mkdir(parents=True, exist_ok=True)
    out_csv = results / f"boundary-overhead-{datetime.datetime.now().strftime('%Y%m%d-%H%M%S')}.csv"
    common = {"run.vtk": False, "run.checkpoint_seconds": 0, "test.target_strain": args.strain}
    rows = []
    with open(out_csv, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["dim", "case", "rep", "seconds_per_10k_steps", "pair_seconds_per_10k_steps", "shear_steps",
                    "particles", "load1", "wall_row_seconds_per_10k_steps"])
        for dim in [int(d) for d in args.dims.split(",")]:
            config = ROOT / "configs" / f"{'biaxial' if dim == 2 else 'triaxial'}-{args.preset}.toml"
            specimen = Path(getattr(args, f"specimen_{dim}d")) if getattr(args, f"specimen_{dim}d") else None
            if specimen is None and (work / f"{dim}d-prepare" / "specimen.csv").exists():
                specimen = work / f"{dim}d-prepare" / "specimen.csv"  # (an earlier call's, same --work)
            if specimen is None:
                print(f"{dim}D: preparing the specimen (a rigid run of {config.name}) ...", flush=True)
                flexdem_run(exe, config, work / f"{dim}d-prepare", dict(common, **{"test.boundary": "rigid"}),
                            args.threads)
                specimen = work / f"{dim}d-prepare" / "specimen.csv"
            settings_of = dict(cases(dim))
            case_settings = lambda name: dict(common, **settings_of[name], **{"specimen.file": str(specimen)})
            for rep in range(args.reps):
                parts = segmented(exe, config, work, dim, rep, case_settings, args.strain, args.segments,
                                  args.threads) if args.segments > 1 else None
                for name in settings_of:
                    tag = case_tag(dim, name)
                    out = work / f"{tag}-{rep}"
                    case = case_settings(name)
                    if parts:
                        s = parts[name]
                    elif window:
                        stopped = stopped_at(exe, config, work, tag, case, window[0], args.threads)
                        if out.exists():
                            shutil.rmtree(out)
                        shutil.copytree(stopped, out)
                        s = flexdem_resume(exe, out, window[1], args.threads)
                    else:
                        s = flexdem_run(exe, config, out, case, args.threads)
                    load = os.getloadavg()[0]
                    step, pairs = s["seconds_per_10k_steps"], s["pair_seconds_per_10k_steps"]
                    walls = s["wall_row_seconds_per_10k_steps"]
                    rows.append((dim, name, step, step / pairs, walls / pairs))
                    w.writerow([dim, name, rep, f"{step:.6g}", f"{pairs:.6g}", s["shear_steps"],
                                s["n_particles"], f"{load:.2f}", f"{walls:.6g}"])
                    f.flush()
                    print(f"  {dim}D {name:<18} rep {rep}: {step:.4g} s / 10k steps, {step / pairs:.4f} x the "
                          f"particle pairs, of it particle-wall {walls / pairs:.4f} ({s['shear_steps']} shear steps, "
                          f"load {load:.2f})", flush=True)
    print("\nseconds per 10,000 shear steps (median, fastest rep) and the step in units of the same run's\n"
          "particle-pair time (median), each as a ratio to the rigid boundary; of it the particle-wall\n"
          "contacts (and the triangles' planes), in the same units")
    for dim in sorted({r[0] for r in rows}):
        times = lambda name, k=2: [r[k] for r in rows if r[0] == dim and r[1] == name]
        base_med, base_min = statistics.median(times("rigid")), min(times("rigid"))
        base_rel, base_walls = statistics.median(times("rigid", 3)), statistics.median(times("rigid", 4))
        for name, _ in cases(dim):
            med, low, rel = statistics.median(times(name)), min(times(name)), statistics.median(times(name, 3))
            print(f"  {dim}D {name:<18} median {med:7.4g} s x {med / base_med:.3f}   fastest {low:7.4g} s x "
                  f"{low / base_min:.3f}   per pair time {rel:.4f} x {rel / base_rel:.3f} "
                  f"({100 * (rel / base_rel - 1):+.1f}%), particle-wall {statistics.median(times(name, 4)):.4f} "
                  f"({statistics.median(times(name, 4)) - base_walls:+.4f})")
    print(f"\nruns: {out_csv}")


if __name__ == "__main__":
    main()
