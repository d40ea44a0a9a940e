"""The stretch system's factor against body size (issue 30): an elastic cube of n^3
particles (1 cm spacing, E = 2e7 Pa, resting on the floor) on the corotated path
(``elasticity = "corotated"``), shipped settings otherwise. Per size: particles, the
matrix's entries, the factorisation's time and the memory it takes (the process's
resident size before and after, so the library's own allocations count), one
substitution with three right-hand sides, and the mean wall time of a step over the
steps after the first (2 threads), with its conjugate-gradient iterations and its
preconditioner (the factor up to FACTOR_PARTICLES, Jacobi above); then the
exponents of factor time, memory and step time in the particle count (least squares on
the logs).

    .venv/bin/python benchmarks/bench_stretch_factor.py [--sides 10 14 20 27] [--steps 10]
"""

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

SCENE = """
name = "block"
[simulation]
duration = 1.0
particle_spacing = 0.01
gravity = [0.0, 0.0, -9.81]
elasticity = "corotated"
solver = "dfsph"
[container]
min = [0.0, 0.0, 0.0]
max = [{box}, {box}, {box}]
[materials.m]
rest_density = 1000.0
gas_constant = 1000.0
phase = "elastic"
youngs_modulus = 2e7
[[objects]]
name = "b"
shape = "box"
material = "m"
min = [0.05, 0.05, 0.0]
max = [{hi}, {hi}, {top}]
"""


def rss():
    """Resident set size of this process (bytes)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def one(side, steps):
    from sphpipe.scene import load_scene
    from sphpipe.sim.model import build
    from sphpipe.sim.solids import stretch_system
    from sphpipe.sim.solver import Solver

    L = side * 0.01
    path = Path(tempfile.mkdtemp()) / "block.toml"
    path.write_text(SCENE.format(box=L + 0.1, hi=0.05 + L, top=L), encoding="utf-8")
    sol = Solver(*build(load_scene(path)))
    sol.prime()
    cor = sol.scheme.elastic_solve
    # the factorisation alone: assembled and factorised outside the step, memory measured
    sol.step(sol.choose_dt())  # JIT, and the first factor
    el = cor.el
    # the block's free particles (the step factors it only up to FACTOR_PARTICLES)
    pids = np.flatnonzero(cor.free & el.solids.is_elastic).astype(np.int64)
    ks = el.pids
    a = stretch_system.assemble(ks, pids, el.bonds, cor.modulus, cor.coef, cor.wgt,
                                el.mass, 1e-3)
    before = rss()
    t0 = time.perf_counter()
    f = stretch_system.Factor(pids, a, 1e-3, None)
    factor_s = time.perf_counter() - t0
    memory = rss() - before
    r = np.random.default_rng(0).normal(size=(3, len(el.mass)))
    z = np.zeros_like(r)
    f.solve(r, z)
    t0 = time.perf_counter()
    for _ in range(5):
        f.solve(r, z)
    solve_s = (time.perf_counter() - t0) / 5
    del f
    its, walls = [], []
    for _ in range(steps):
        t0 = time.perf_counter()
        sol.step(sol.choose_dt())
        walls.append(time.perf_counter() - t0)
        its.append(cor.iterations)
    return dict(n=len(pids), nnz=a.nnz, factor_s=factor_s, memory=memory, solve_s=solve_s,
                step_s=float(np.median(walls)), its=float(np.mean(its)),
                factored=bool(cor.factors))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sides", type=int, nargs="+", default=[10, 14, 20, 27])
    ap.add_argument("--steps", type=int, default=10)
    args = ap.parse_args()
    print(f"{'particles':>9} {'entries':>10} {'factor s':>9} {'memory MB':>10} "
          f"{'subst ms':>9} {'step ms':>8} {'CG its':>7}  step's preconditioner", flush=True)
    rows = []
    for side in args.sides:
        r = one(side, args.steps)
        rows.append(r)
        print(f"{r['n']:>9} {r['nnz']:>10} {r['factor_s']:>9.2f} {r['memory'] / 1e6:>10.1f} "
              f"{r['solve_s'] * 1e3:>9.2f} {r['step_s'] * 1e3:>8.1f} {r['its']:>7.1f}  "
              f"{'factor' if r['factored'] else 'Jacobi'}", flush=True)
    if len(rows) > 1:
        for key in ("factor_s", "memory", "solve_s", "step_s"):
            # sizes whose growth the resident size does not resolve (a page pool the
            # library already holds) are left out of the fit
            pts = [(r["n"], r[key]) for r in rows if r[key] > 0]
            if len(pts) < 2:
                print(f"exponent of {key}: too few resolved sizes")
                continue
            n, y = np.log(np.array(pts)).T
            print(f"exponent of {key}: {np.polyfit(n, y, 1)[0]:.2f} ({len(pts)} sizes)")


if __name__ == "__main__":
    main()
