#!/usr/bin/python3
"""Cost per particle-step and peak memory per particle from 10k to 1M particles (3D dense, periodic).

    bench/scaling/run.py [--build build/bench] [--threads 1] [--steps 300] [--max 1000000] [--reps 1] [--lammps]

Sizes: a 10,000-sphere packing, then the 27,600-sphere peer packing (bench/peers) repeated
1, 2x2x2, 3x3x3 and 3x3x4 times (27.6k, 221k, 745k, 994k) in a periodic box: the same local
structure at every size, so that only the memory traffic changes. Each size in its own process
(`peer_bench scale`), so that its peak resident memory (ru_maxrss) is its own. Packings are built
on first use into BUILD/peers (about a minute). With --reps R the sizes run R times in turn
(10k, 27.6k, ..., 994k, 10k, ...), so that a slow spell of the machine falls on every size, and
the ratios are between the medians of each size. With --lammps, LAMMPS (Debian's `lmp`, the
identical work of bench/peers, 1 rank or --threads ranks) runs each size right after flexdem, on the
same packing repeated with its `replicate`: how the reference code's cost grows on this machine,
and flexdem's speed against it at every size. Results: bench/results/scaling-<stamp>.csv (a row
per run, with its rep and code).
"""
import argparse
import csv
import datetime
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench" / "peers"))
import run_peers  # noqa: E402  (the peers' inputs and their runner: one place for the identical work)


def run(cmd, env):
    p = subprocess.run([str(c) for c in cmd], env=env, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"failed: {' '.join(map(str, cmd))}\n{p.stdout[-2000:]}\n{p.stderr[-2000:]}")
    return p.stdout


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default=str(ROOT / "build" / "bench"))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--warmup", type=int, default=50)
    ap.add_argument("--max", type=int, default=1000000, help="largest size to run")
    ap.add_argument("--reps", type=int, default=1, help="rounds over all sizes (ratios of the medians)")
    ap.add_argument("--results", default=str(ROOT / "bench" / "results"))
    ap.add_argument("--lammps", action="store_true", help="LAMMPS on every size too (installed from Debian if missing)")
    args = ap.parse_args()
    if args.lammps:
        run_peers.ensure_peers(["lammps"], True)
    exe = (Path(args.build) / "bench" / "peer_bench").resolve()
    cache = (Path(args.build) / "peers").resolve()
    env = dict(os.environ, OMP_NUM_THREADS=str(args.threads), OMP_WAIT_POLICY="passive")
    small = cache / "scale10k"
    for d, count in ((cache, 0), (small, 10000)):
        if not (d / "packing3d.csv").exists():
            print(f"building the packing in {d} ...", flush=True)
            print(run([exe, "build", "--dim", 3, "--out", d] + (["--count", count] if count else []), env).strip())
    sizes = [(small, "1,1,1", 10000), (cache, "1,1,1", 27600), (cache, "2,2,2", 220800), (cache, "3,3,3", 745200),
             (cache, "3,3,4", 993600)]
    results = Path(args.results)
    results.mkdir(parents=True, exist_ok=True)
    out = results / f"scaling-{datetime.datetime.now().strftime('%Y%m%d-%H%M%S')}.csv"
    sizes = [(d, tiles, n) for d, tiles, n in sizes if n <= args.max]
    costs = {n: [] for _, _, n in sizes}  # ns per particle-step per CPU second, each rep
    peer_costs = {n: [] for _, _, n in sizes}  # LAMMPS's, the same
    with open(out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["particles", "threads", "steps", "rate", "ns_per_particle_step", "peak_bytes_per_particle",
                    "rebuilds", "cpu_share", "load1", "rep", "code", "huge_page_share"])
        for rep in range(args.reps):
            for d, tiles, n in sizes:
                o = run([exe, "scale", "--dim", 3, "--dir", d, "--tiles", tiles, "--steps", args.steps,
                         "--warmup", args.warmup, "--threads", args.threads], env)
                kv = dict(item.split("=", 1) for item in o.split() if "=" in item)
                load = os.getloadavg()[0]
                ns, share = float(kv["ns_per_particle_step"]), float(kv["cpu_share"])
                costs[n].append(ns * share)
                w.writerow([kv["particles"], args.threads, args.steps, kv["rate"], kv["ns_per_particle_step"],
                            kv["peak_bytes_per_particle"], kv["rebuilds"], kv["cpu_share"], f"{load:.2f}", rep,
                            "flexdem", kv.get("huge_page_share", "")])
                f.flush()
                print(f"  {int(kv['particles']):>8} particles: {ns:7.1f} ns/particle-step "
                      f"(per CPU second {ns * share:6.1f}), peak {float(kv['peak_bytes_per_particle']):6.0f} B/particle, "
                      f"{kv['rebuilds']} rebuilds, {100 * float(kv.get('huge_page_share', 0)):.0f}% in huge pages, load {load:.2f}" + (f", rep {rep}" if args.reps > 1 else ""),
                      flush=True)
                if args.lammps:
                    penv = dict(env, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", OMP_NUM_THREADS="1")
                    r = run_peers.run_peer("lammps", 3, args.threads, args, d, penv, tiles=tiles)
                    load = os.getloadavg()[0]
                    pns = 1e9 / r["rate"]
                    pshare = r["cpu_share"] or 1.0
                    peer_costs[n].append(pns * pshare)
                    w.writerow([r["particles"], args.threads, args.steps, f"{r['rate']:.6g}", f"{pns:.4g}", "",
                                r["rebuilds"] if r["rebuilds"] is not None else "", f"{pshare:.4f}", f"{load:.2f}", rep,
                                "lammps", ""])
                    f.flush()
                    print(f"  {r['particles']:>8} particles: {pns:7.1f} ns/particle-step LAMMPS "
                          f"(per CPU second {pns * pshare:6.1f}), flexdem x {pns / ns:.2f} as fast, load {load:.2f}",
                          flush=True)
    if sizes:
        base = statistics.median(costs[sizes[0][2]])
        print("\ncost per particle-step per CPU second relative to the smallest size"
              + (f" (medians of {args.reps} reps)" if args.reps > 1 else "") + ":")
        for _, _, n in sizes:
            c = costs[n]
            spread = f"   (reps x {min(c) / base:.2f} .. x {max(c) / base:.2f})" if len(c) > 1 else ""
            print(f"  {n:>8}: {statistics.median(c):6.1f} ns  x {statistics.median(c) / base:.2f}{spread}")
        if args.lammps:
            pbase = statistics.median(peer_costs[sizes[0][2]])
            print("\nLAMMPS, the same (relative to its own smallest size), and flexdem's speed against it:")
            for _, _, n in sizes:
                pc = statistics.median(peer_costs[n])
                print(f"  {n:>8}: {pc:6.1f} ns  x {pc / pbase:.2f}   flexdem x {pc / statistics.median(costs[n]):.2f} as fast")
    print(f"\nresults: {out}")


if __name__ == "__main__":
    main()
