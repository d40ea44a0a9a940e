"""Throughput of the fluid solver on the 40k-particle dam break (issue: foundation, Speed).

Prints particle-steps per second (fluid particles x steps / wall time), seconds per
step, and the JIT start-up cost cold (empty Numba cache) and warm (from the cache),
each measured in a fresh subprocess so that the two are honest.

    .venv/bin/python benchmarks/bench_fluid.py [--steps 200] [--repeats 3] [--scale 1]

Run on a quiet machine and quote the median; two-thread runs suffer badly when
another process loads the machine (measured 8 -> 48 ms a step).
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenes" / "dam_break.toml"

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver
overrides = json.loads(sys.argv[5]) if len(sys.argv) > 5 else []
loaded = load_scene(sys.argv[1], scale=float(sys.argv[2]), overrides=overrides)
model, state, bx = build(loaded)
solver = Solver(model, state, bx)
solver.prime()
dt = solver.choose_dt()
solver.step(dt)
t_ready = time.perf_counter() - t0
steps = int(sys.argv[3])
for r in range(int(sys.argv[4])):
    t1 = time.perf_counter()
    s1 = solver.time
    for _ in range(steps):
        solver.step(solver.choose_dt())
    el = time.perf_counter() - t1
    print("RUN", state.n, len(bx), steps, el, solver.time - s1, flush=True)
print("STARTUP", t_ready, flush=True)
"""


def run_child(cache_dir, scale, steps, repeats, scene=SCENE, overrides=()):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    out = subprocess.run([sys.executable, "-c", CHILD, str(scene), str(scale), str(steps),
                          str(repeats), json.dumps(list(overrides))], env=env,
                         capture_output=True, text=True, check=True)
    runs, startup = [], None
    for line in out.stdout.splitlines():
        parts = line.split()
        if parts[0] == "RUN":
            runs.append((int(parts[1]), int(parts[2]), int(parts[3]), float(parts[4]),
                         float(parts[5])))
        elif parts[0] == "STARTUP":
            startup = float(parts[1])
    return runs, startup


def measure(scene, scale, steps, repeats, cold=True, cold_steps=1, overrides=(), sim=None):
    """Time ``scene`` in fresh subprocesses on an empty Numba cache.

    The cold run (``cold_steps`` steps) fills the cache; code first reached later in a
    run (phase change, say) would otherwise be compiled inside the timed steps.
    Returns (moving particles, wall particles, median seconds per step, cold start-up s
    or None, warm start-up s); ``sim`` (a list) receives the median wall seconds per
    simulated second. ``overrides``: scene --set assignments."""
    cache = Path(tempfile.mkdtemp(prefix="sphpipe-numba-"))
    try:
        t_cold = run_child(cache, scale, cold_steps, 1, scene, overrides)[1] if cold else None
        runs, warm = run_child(cache, scale, steps, repeats, scene, overrides)
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    n, nb = runs[0][0], runs[0][1]
    per_step = statistics.median(r[3] / r[2] for r in runs)
    if sim is not None:
        sim.append(statistics.median(r[3] / r[4] for r in runs))
    return n, nb, per_step, t_cold, warm


def compare(cases, argv=None, cold_steps=1):
    """Time each (label, scene, target million particle-steps/s or None[, overrides])
    with :func:`measure` and print the rates, the wall seconds per simulated second, and
    the rates' ratio to the last case (the yardstick of the same run). Command-line
    options --steps, --repeats, --scale."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scale", type=float, default=1.0)
    args = ap.parse_args(argv)
    print(f"threads: {os.environ.get('NUMBA_NUM_THREADS', 'all cores')} ({os.cpu_count()} cpus)")
    rates = {}
    for label, scene, target, *more in cases:
        sim = []
        n, nb, per_step, cold, warm = measure(scene, args.scale, args.steps, args.repeats,
                                              cold_steps=cold_steps,
                                              overrides=more[0] if more else (), sim=sim)
        rates[label] = n / per_step / 1e6
        verdict = ("" if target is None else
                   f"  target {target:.1f}: {'met' if rates[label] >= target else 'MISSED'}")
        print(f"{label}: {n} particles + {nb} wall; {per_step * 1e3:.2f} ms/step; "
              f"{rates[label]:.2f} million particle-steps/s{verdict}; "
              f"{sim[0]:.1f} wall s per simulated s; start-up cold "
              f"{cold:.1f} s, cached {warm:.1f} s")
    base = rates[cases[-1][0]]
    for label, rate in rates.items():
        print(f"  {label}: {rate / base:.2f} x {cases[-1][0]}")
    return rates


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scale", type=float, default=1.0)
    args = ap.parse_args()
    n, nb, per_step, cold, warm = measure(SCENE, args.scale, args.steps, args.repeats)
    print(f"scene: {SCENE.name} scale {args.scale}: {n} fluid + {nb} wall particles")
    print(f"threads: {os.environ.get('NUMBA_NUM_THREADS', 'all cores')} ({os.cpu_count()} cpus)")
    print(f"seconds per step (median of {args.repeats} x {args.steps} steps): "
          f"{per_step * 1e3:.2f} ms")
    print(f"fluid particle-steps per second: {n / per_step / 1e6:.2f} million")
    print(f"start-up to first step, cold JIT: {cold:.1f} s; from Numba cache: {warm:.1f} s")


if __name__ == "__main__":
    main()
