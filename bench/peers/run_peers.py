#!/usr/bin/python3
"""flexdem against LAMMPS and LIGGGHTS on the same dense periodic packing, side by side.

    bench/peers/run_peers.py [--build build/bench] [--steps 10000] [--reps 3] [--dims 3,2]
                             [--threads 1,2] [--codes flexdem,lammps,liggghts] [--no-install]

1. Installs the Debian packages `lammps` and `liggghts` if `lmp` / `liggghts` are missing
   (as root; otherwise it says what to install).
2. Builds the dense periodic packing once with flexdem (`peer_bench build`: random insertion,
   isotropic compression by radius growth to porosity 0.394 in 3D / 0.18 in 2D) and exports it
   as a LAMMPS data file, cached in <build>/peers/.
3. Runs the identical work in every code: linear springs kn = 1.2e8, kt = 1e8 N/m, tangential
   history, Coulomb friction 0.2, no damping, no gravity, no rolling resistance, dt = 1e-3 s,
   neighbour skin 0.2 m, velocities and histories zero at the start; a warm-up of --warmup steps,
   then --steps timed steps (each code's own timer of the timed run: LAMMPS's "Loop time",
   flexdem's clock around Simulation::run). 1 or 2 MPI ranks (LAMMPS, LIGGGHTS: newton off)
   or OpenMP threads (flexdem). The codes alternate (A B C A B C ...) --reps times.
4. Prints the median throughput [particle-steps/s] and the ratio flexdem / peer per dimension
   and thread count, and in 3D checks that flexdem's mean stress (contact virial) after the
   timed steps agrees with LAMMPS's within 1%. Raw runs and the summary go to CSV files under
   bench/results/.

Only the standard library; /usr/bin/python3.
"""
import argparse
import csv
import datetime
import os
import re
import shutil
import socket
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

# The same for both codes: the contact virial pressure (LAMMPS needs no temperature, LIGGGHTS
# wants one named) after a warm-up and the timed run.
RUN = """\
compute pv all pressure {temp} virial
variable pv equal c_pv
thermo_style custom step c_pv
thermo_modify norm no
thermo {steps}
run {warmup}
run {steps}
print "PEER_PV ${{pv}}"
"""

LAMMPS_IN = """\
units si
atom_style sphere
atom_modify map array
dimension {dim}
boundary p p p
newton off
comm_modify vel yes
read_data {data}
{replicate}
neighbor 0.2 bin
neigh_modify delay 0 every 1 check yes
# Kn, Kt [N/m] (force/distance: LAMMPS's Hookean gran styles take them as spring constants),
# gamma_n = gamma_t = 0 (no damping), xmu = 0.2, dampflag 0
pair_style gran/hooke/history 1.2e8 1.0e8 0.0 0.0 0.2 0
pair_coeff * *
timestep 0.001
fix 1 all nve/sphere{disc}
{enforce2d}
{run}"""

LIGGGHTS_IN = """\
atom_style granular
atom_modify map array
dimension {dim}
boundary p p p
newton off
communicate single vel yes
units si
read_data {data}
{replicate}
neighbor 0.2 bin
neigh_modify delay 0
# hooke/stiffness: kn, kt are the spring constants [N/m]; no damping
fix m1 all property/global kn peratomtypepair 1 1.2e8
fix m2 all property/global kt peratomtypepair 1 1.0e8
fix m3 all property/global gamman peratomtypepair 1 0.0
fix m4 all property/global gammat peratomtypepair 1 0.0
fix m5 all property/global coefficientFriction peratomtypepair 1 0.2
pair_style gran model hooke/stiffness tangential history
pair_coeff * *
timestep 0.001
fix integr all nve/sphere
{enforce2d}
{run}"""


def ensure_peers(codes, install):
    """The Debian packages of the peer codes asked for (`codes`), installed if missing."""
    missing = [p for p, exe in (("lammps", "lmp"), ("liggghts", "liggghts")) if p in codes and shutil.which(exe) is None]
    if not missing:
        return
    if not install or os.geteuid() != 0:
        sys.exit(f"missing {' '.join(missing)}: apt-get install -y {' '.join(missing)} (as root)")
    print(f"installing {' '.join(missing)} from Debian ...", flush=True)
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    subprocess.run(["apt-get", "install", "-y", "-qq", *missing], check=True, env=env, stdout=subprocess.DEVNULL)


BIND = "core"  # mpirun --bind-to (set from --bind)


def mpi(ranks):
    if ranks <= 1:
        return []
    return ["mpirun", "-np", str(ranks), "--bind-to", BIND]


def run(cmd, env, cwd):
    p = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"failed ({p.returncode}): {' '.join(map(str, cmd))}\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}")
    return p.stdout


def run_peer(code, dim, threads, args, cache, env, tiles=None):
    """The peer's timed run on the packing in `cache` (args: steps, warmup); tiles "a,b,c": the packing
    repeated that many times along x, y, z first (LAMMPS's replicate: bench/scaling)."""
    data = cache / f"packing{dim}d.data"
    template = LAMMPS_IN if code == "lammps" else LIGGGHTS_IN
    script = cache / f"in.{code}{dim}d"
    tail = RUN.format(temp="NULL" if code == "lammps" else "thermo_temp", steps=args.steps, warmup=args.warmup)
    replicate = f"replicate {tiles.replace(',', ' ')}" if tiles and tiles != "1,1,1" else ""
    script.write_text(template.format(dim=dim, data=data, run=tail, replicate=replicate,
                                      disc=" disc" if dim == 2 else "",
                                      enforce2d="fix 2d all enforce2d" if dim == 2 else ""))
    exe = "lmp" if code == "lammps" else "liggghts"
    out = run([*mpi(threads), exe, "-in", str(script), "-log", "none", "-echo", "none"], env, cache)
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", out)
    pv = re.findall(r"PEER_PV ([0-9.eE+-]+)", out)
    if not loops or not pv:
        sys.exit(f"could not read {code}'s output:\n{out[-3000:]}")
    seconds, _, steps, natoms = loops[-1]
    natoms = int(natoms)  # (after a replicate: the timed run's, not the data file's)
    cpu = re.findall(r"([0-9.]+)% CPU use with", out)  # LAMMPS only: per task, of the timed loop
    builds = re.findall(r"Neighbor list builds = (\d+)", out)
    return {"rate": natoms * int(steps) / float(seconds), "seconds": float(seconds), "mean_stress": float(pv[-1]),
            "coordination": "", "cpu_share": float(cpu[-1]) / 100 if cpu else None, "particles": natoms,
            "rebuilds": int(builds[-1]) if builds else None}


def run_flexdem(dim, threads, args, cache, env):
    out = run([str(args.peer_bench), "run", "--dim", str(dim), "--dir", str(cache), "--steps", str(args.steps),
               "--warmup", str(args.warmup), "--threads", str(threads)], dict(env, OMP_NUM_THREADS=str(threads)), cache)
    kv = dict(item.split("=", 1) for item in out.split() if "=" in item)
    return {"rate": float(kv["rate"]), "seconds": float(kv["seconds"]), "mean_stress": float(kv["mean_stress"]),
            "coordination": float(kv["coordination"]), "cpu_share": float(kv["cpu_share"])}


def handoff_ns(build):
    """One-way core-to-core hand-off of a cache line [ns] (bench/machine), or None without the probe.
    The 2-thread ratios follow it: on this VM about 60 ns in one placement of its two vCPUs and
    about 210 ns in another (bench/README)."""
    probe = Path(build) / "bench" / "machine_probe"
    if not probe.exists():
        return None
    p = subprocess.run([str(probe), "--handoff-only"], capture_output=True, text=True)
    try:
        return float(p.stdout.split(":")[1].split()[0])
    except (IndexError, ValueError):
        return None


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default=str(ROOT / "build" / "bench"), help="flexdem build with the benchmarks")
    ap.add_argument("--cache", default="", help="packings and peer inputs (default BUILD/peers)")
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--warmup", type=int, default=100)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--dims", default="3,2")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--codes", default="flexdem,lammps,liggghts")
    ap.add_argument("--results", default=str(ROOT / "bench" / "results"))
    ap.add_argument("--no-install", action="store_true")
    ap.add_argument("--wait-policy", default="passive",
                    help="OMP_WAIT_POLICY for flexdem (passive: waiting threads sleep; see bench/README.md)")
    ap.add_argument("--bind", choices=["core", "none"], default="core",
                    help="core: each MPI rank and each flexdem thread bound to its own core (mpirun --bind-to core, "
                         "OMP_PROC_BIND=true OMP_PLACES=cores); none: left to the scheduler")
    args = ap.parse_args()
    args.peer_bench = (Path(args.build) / "bench" / "peer_bench").resolve()
    if not args.peer_bench.exists():
        sys.exit(f"{args.peer_bench} not found: cmake --preset bench && cmake --build --preset bench -j2")
    cache = (Path(args.cache) if args.cache else Path(args.build) / "peers").resolve()
    cache.mkdir(parents=True, exist_ok=True)
    dims = [int(d) for d in args.dims.split(",")]
    threads = [int(t) for t in args.threads.split(",")]
    codes = args.codes.split(",")
    if any(c in ("lammps", "liggghts") for c in codes):
        ensure_peers(codes, not args.no_install)
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMP_WAIT_POLICY=args.wait_policy)
    global BIND
    BIND = args.bind
    if args.bind == "core":
        env.update(OMP_PROC_BIND="true", OMP_PLACES="cores")
    else:
        env.update(OMP_PROC_BIND="false")
        env.pop("OMP_PLACES", None)
    env.pop("OMP_NUM_THREADS", None)
    for d in dims:
        if not (cache / f"packing{d}d.data").exists():
            print(f"building the {d}D packing into {cache} ...", flush=True)
            print(run([str(args.peer_bench), "build", "--dim", str(d), "--out", str(cache)],
                      dict(env, OMP_NUM_THREADS="1"), cache).strip(), flush=True)

    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    results = Path(args.results)
    results.mkdir(parents=True, exist_ok=True)
    raw_path = results / f"peers-{stamp}-runs.csv"
    rows = []
    handoff = [handoff_ns(args.build)]
    print(f"{args.steps} timed steps after {args.warmup}, {args.reps} alternating repeats; "
          f"host {socket.gethostname()}, {os.cpu_count()} cpus, load {os.getloadavg()[0]:.2f}, "
          f"core-to-core hand-off {handoff[0] if handoff[0] else float('nan'):.0f} ns", flush=True)
    with open(raw_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["dim", "threads", "code", "rep", "rate", "seconds", "mean_stress", "coordination", "cpu_share",
                    "cpu_rate", "load1"])
        for rep in range(args.reps):
            for d in dims:
                for t in threads:
                    for code in codes:  # A B C, then again: drifts of the machine hit every code alike
                        r = run_flexdem(d, t, args, cache, env) if code == "flexdem" else \
                            run_peer(code, d, t, args, cache, env)
                        r.update(dim=d, threads=t, code=code, rep=rep)
                        # Throughput per CPU second actually given to each thread/rank: on a shared
                        # machine the steadier measure (where the code reports its CPU share).
                        r["cpu_rate"] = r["rate"] / r["cpu_share"] if r["cpu_share"] else None
                        rows.append(r)
                        load = os.getloadavg()[0]
                        w.writerow([d, t, code, rep, f"{r['rate']:.6g}", f"{r['seconds']:.6g}",
                                    f"{r['mean_stress']:.9g}", r["coordination"],
                                    f"{r['cpu_share']:.3f}" if r["cpu_share"] else "",
                                    f"{r['cpu_rate']:.6g}" if r["cpu_rate"] else "", f"{load:.2f}"])
                        f.flush()
                        print(f"  rep {rep} {d}D {t} thr {code:<9} {r['rate']:.4g} p-steps/s  "
                              f"mean stress {r['mean_stress']:.6g} Pa  cpu share "
                              f"{r['cpu_share'] if r['cpu_share'] else float('nan'):.2f}  (load {load:.2f})", flush=True)

    handoff.append(handoff_ns(args.build))

    def median(d, t, code, key="rate"):
        v = [r[key] for r in rows if r["dim"] == d and r["threads"] == t and r["code"] == code and r[key] is not None]
        return statistics.median(v) if v else None

    summary_path = results / f"peers-{stamp}-summary.csv"
    ok = True
    with open(summary_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["dim", "threads", "code", "median_rate", "flexdem_over_code", "median_cpu_rate",
                    "flexdem_over_code_cpu", "mean_stress", "stress_vs_flexdem"])
        print("\nmedian particle-steps/s, and flexdem / peer (same run)")
        print(f"{'':4} {'thr':>3} " + " ".join(f"{c:>12}" for c in codes) + "   " +
              " ".join(f"{'fd/' + c:>12}" for c in codes if c != "flexdem"))
        for d in dims:
            for t in threads:
                med = {c: median(d, t, c) for c in codes}
                line = f"{d}D   {t:>3} " + " ".join(f"{med[c]:>12.4g}" for c in codes) + "   "
                extra = ""
                for c in codes:
                    ratio = med["flexdem"] / med[c] if "flexdem" in med and med[c] else None
                    s_c = median(d, t, c, "mean_stress")
                    s_f = median(d, t, "flexdem", "mean_stress") if "flexdem" in med else None
                    cr_c, cr_f = median(d, t, c, "cpu_rate"), median(d, t, "flexdem", "cpu_rate")
                    cpu_ratio = cr_f / cr_c if cr_c and cr_f else None
                    w.writerow([d, t, c, f"{med[c]:.6g}", f"{ratio:.4f}" if ratio else "",
                                f"{cr_c:.6g}" if cr_c else "", f"{cpu_ratio:.4f}" if cpu_ratio else "", f"{s_c:.9g}",
                                f"{(s_c - s_f) / s_f:+.3e}" if s_f else ""])
                    if c != "flexdem":
                        line += f" {ratio:>12.2f}" if ratio else f" {'-':>12}"
                    if c == "lammps" and cpu_ratio:
                        extra = f"   (per CPU second: fd/lammps {cpu_ratio:.2f})"
                print(line + extra)
        if 3 in dims and "flexdem" in codes and "lammps" in codes:
            print("\n3D mean stress after the timed steps (contact virial, compression positive):")
            for t in threads:
                s_f, s_l = median(3, t, "flexdem", "mean_stress"), median(3, t, "lammps", "mean_stress")
                rel = (s_f - s_l) / s_l
                good = abs(rel) <= 0.01
                ok = ok and good
                print(f"  {t} thr: flexdem {s_f:.6g} Pa, LAMMPS {s_l:.6g} Pa, difference {100 * rel:+.3f}%  "
                      f"{'OK (within 1%)' if good else 'FAIL (more than 1%)'}")
    if "flexdem" in codes and 1 in threads and 2 in threads:
        print("\nflexdem 2 threads / 1 thread: " +
              ", ".join(f"{d}D {median(d, 2, 'flexdem') / median(d, 1, 'flexdem'):.2f}" for d in dims) +
              "  (core-to-core hand-off before / after: " +
              " / ".join(f"{h:.0f} ns" if h else "-" for h in handoff) + ")")
    print(f"\nruns: {raw_path}\nsummary: {summary_path}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
