"""Time to a simulated second, side by side with SPlisHSPlasH (issue 12).

SPlisHSPlasH's DamBreakModel geometry (benchmarks/dam_break_splishsplash.toml: a 1 m cube
of water, spacing 0.0288 m, 39,304 particles, closed 4 x 3 x 1.5 m box, 0.5 s simulated),
run in one invocation by sphpipe (DFSPH and WCSPH) and by SPlisHSPlasH 2.19 (DFSPH and
WCSPH with volume-map walls; benchmarks/splishsplash_dambreak.py, the optional bench
dependency ``pysplishsplash``). Every run is a child process with 2 threads
(NUMBA_NUM_THREADS, OMP_NUM_THREADS), timed over its time stepping only (set-up, JIT
compilation and SPlisHSPlasH's volume maps excluded). Prints wall seconds per simulated
second, steps, mean dt, iterations, the density error and the ratios.

    .venv/bin/python benchmarks/bench_vs_splishsplash.py [--duration 0.5] [--threads 2]
        [--skip-splishsplash] [--skip-wcsph]

Target (issue 12): sphpipe DFSPH at most 1.0x SPlisHSPlasH DFSPH's wall time per
simulated second; goal 0.6x. The machine is shared and noisy: run it on a quiet one.
"""

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SCENE = HERE / "dam_break_splishsplash.toml"

CHILD = r"""
import json, sys, time
import numpy as np
from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver
scene, solver_name, duration = sys.argv[1], sys.argv[2], float(sys.argv[3])
t0 = time.perf_counter()
loaded = load_scene(scene, overrides=[f'simulation.solver="{solver_name}"'])
model, state, bx = build(loaded)
sv = Solver(model, state, bx)
sv.prime()
sv.step(sv.choose_dt())          # JIT compilation (or cache load) happens here
setup = time.perf_counter() - t0
t_start, s_start = sv.time, sv.steps
stats = []
def record(s):
    stats.append([s.scheme.stats().get(k, 0.0) for k in
                  ("density_iterations", "divergence_iterations", "compression_mean",
                   "compression_max")])
t1 = time.perf_counter()
sv.advance_to(duration, on_step=record)
wall = time.perf_counter() - t1
st = np.array(stats) if stats else np.zeros((1, 4))
sim = sv.time - t_start
steps = sv.steps - s_start
print("RESULT " + json.dumps({
    "solver": solver_name, "particles": int(state.n), "wall_s": wall, "setup_s": setup,
    "sim_time": sim, "steps": steps, "wall_per_sim_s": wall / sim, "mean_dt": sim / steps,
    "ms_per_step": 1e3 * wall / steps, "pairs_per_particle": getattr(getattr(sv.scheme, "list", None), "pairs", 0) / state.n,
    "mean_density_iterations": float(st[:, 0].mean()) if solver_name == "dfsph" else None,
    "mean_divergence_iterations": float(st[:, 1].mean()) if solver_name == "dfsph" else None,
    "mean_density_error": float(st[:, 2].mean()) if solver_name == "dfsph" else None,
    "max_density_error": float(st[:, 3].max()) if solver_name == "dfsph" else None}))
"""


def run_sphpipe(solver, duration, threads):
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    out = subprocess.run([sys.executable, "-c", CHILD, str(SCENE), solver, str(duration)],
                         env=env, capture_output=True, text=True)
    for line in out.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"sphpipe {solver} failed: {out.stderr.strip().splitlines()[-1:]}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=0.5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--skip-splishsplash", action="store_true")
    ap.add_argument("--skip-wcsph", action="store_true")
    args = ap.parse_args()
    rows = {}
    for solver in ("dfsph",) + (() if args.skip_wcsph else ("wcsph",)):
        rows[f"sphpipe {solver}"] = run_sphpipe(solver, args.duration, args.threads)
        print(f"sphpipe {solver}: {json.dumps(rows[f'sphpipe {solver}'])}", flush=True)
    if not args.skip_splishsplash:
        sys.path.insert(0, str(HERE))
        from splishsplash_dambreak import run_splishsplash
        for method in ("dfsph",) + (() if args.skip_wcsph else ("wcsph",)):
            try:
                r = run_splishsplash(method, duration=args.duration, threads=args.threads)
            except RuntimeError as e:
                print(f"SPlisHSPlasH {method}: not run ({e})")
                continue
            rows[f"SPlisHSPlasH {method}"] = r
            print(f"SPlisHSPlasH {method}: {json.dumps(r)}", flush=True)
    print()
    print(f"{'run':<20} {'particles':>9} {'steps':>6} {'mean dt':>9} {'ms/step':>8} "
          f"{'wall/sim s':>10} {'iter d/v':>9} {'rho err mean/max':>17}")
    for name, r in rows.items():
        it = (f"{r['mean_density_iterations']:.1f}/{r['mean_divergence_iterations']:.2f}"
              if r.get("mean_density_iterations") is not None else "-")
        err = (f"{r['mean_density_error']:.1e}/{r.get('max_density_error') or 0:.1e}"
               if r.get("mean_density_error") is not None else "-")
        ms = r.get("ms_per_step", 1e3 * r["wall_s"] / max(r["steps"], 1))
        print(f"{name:<20} {r['particles']:>9} {r['steps']:>6} {r['mean_dt']:>9.2e} {ms:>8.1f} "
              f"{r['wall_per_sim_s']:>10.1f} {it:>9} {err:>17}")
    ref = rows.get("SPlisHSPlasH dfsph")
    if ref:
        for name in ("sphpipe dfsph", "sphpipe wcsph"):
            if name in rows:
                print(f"{name} / SPlisHSPlasH dfsph: "
                      f"{rows[name]['wall_per_sim_s'] / ref['wall_per_sim_s']:.2f}x "
                      "(target <= 1.0x, goal 0.6x)")
    if "sphpipe wcsph" in rows:
        print(f"sphpipe dfsph / sphpipe wcsph: {rows['sphpipe dfsph']['wall_per_sim_s'] / rows['sphpipe wcsph']['wall_per_sim_s']:.2f}x")


if __name__ == "__main__":
    main()
