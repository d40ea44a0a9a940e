"""Where the implicit elastic step's time goes (issue 13): each pass of the solve's
operator and a whole elastic step, timed on a paper scene part-way through its run.

Runs the scene on `dfsph` with `elasticity = "implicit"` to ``--at`` seconds, then times
(median of ``--repeats`` calls) the deformation pass, the stress increment, the pair pass
(stress and zero-energy forces), the contact increment, one whole operator product
(force_increment) and one whole elastic step (prepare, CG solve, forces), and prints the
elastic particles, bonds and the CG iterations of that step.

    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_implicit_kernels.py \\
        [--scene fig01_merge] [--scale 1] [--at 0.03] [--repeats 30]
"""

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from sphpipe.scene import load_scene
from sphpipe.sim.solids import implicit_elastic as ie
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

SCENES = Path(__file__).resolve().parents[1] / "scenes"


def timed(f, repeats):
    f()  # compile / warm
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        out.append(time.perf_counter() - t)
    return statistics.median(out) * 1e3


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="fig01_merge")
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--at", type=float, default=0.03)
    ap.add_argument("--repeats", type=int, default=30)
    args = ap.parse_args()
    loaded = load_scene(SCENES / f"{args.scene}.toml", scale=args.scale, overrides=[
        'simulation.solver="dfsph"', 'simulation.elasticity="implicit"'])
    sol = Solver(*build(loaded))
    sol.advance_to(args.at)
    imp = sol.elastic_solve
    el, b = imp.el, imp.el.bonds
    dt = 1e-3
    w = np.random.default_rng(0).normal(size=imp.vel.shape)
    out = np.zeros_like(w)
    ident, zero = imp.ident, imp.zero_x0   # the operator's own identity map and zero x0
    rows = [
        ("deformation pass", lambda: ie.deformation(
            w, ident, el.pids, b.offsets, b.nbr, zero, b.d, b.active, False, imp.dF)),
        ("stress increment", lambda: ie.stress_increment(
            el.pids, imp.F, imp.dF, el.lam, el.shear, el.damping, dt * dt, dt, imp.dP)),
        ("pair pass", lambda: ie.pair_forces(
            w, ident, el.force_pids, b.offsets, b.nbr, b.rev, b.x0, b.active, b.vd,
            b.vd_rev, imp.dP, imp.dF, b.vol, imp.wgt, imp.ak, imp.coef, dt * dt, False, imp.rot,
            imp.ep, out)),
    ]
    if imp.contact is not None:
        rows.append(("contact increment", lambda: imp.contact.increment(w, dt * dt, out)))
    rows.append(("operator product", lambda: imp.force_increment(w, dt, out)))
    print(f"{args.scene} at --scale {args.scale}, t = {sol.time:.3f} s: "
          f"{len(el.pids)} elastic particles, {int(b.active.sum())} bonds in "
          f"{len(b.nbr)} slots")
    for name, f in rows:
        print(f"{name:<20} {timed(f, args.repeats):8.2f} ms")
    step = timed(lambda: imp.step(sol.state, dt, imp.contact), max(3, args.repeats // 6))
    print(f"{'elastic step':<20} {step:8.2f} ms ({imp.iterations} CG iterations at dt = 1 ms)")


if __name__ == "__main__":
    main()
