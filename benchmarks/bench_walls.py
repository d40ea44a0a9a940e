"""What the walls cost per step, before (WCSPH) and after (DFSPH) (issue 12).

A scene of about 2,700 body particles in a 0.3 x 0.3 x 0.5 m box (scenes/elastic_elastic.toml,
paper Fig. 8: two elastic bodies, ~20,000 wall particles): time per step of each solver
as it is, and the same steps with the walls' share taken out (their particles hidden
from every pass: the physics is then wrong, only the timing is meant), so that the
difference is what the walls cost. Target: the walls cost no more than the particles
they touch, i.e. their share of a step is at most the share of pairs they make.

    .venv/bin/python benchmarks/bench_walls.py [--steps 200] [--repeats 5] [--threads 2]
"""

import argparse
import statistics
import time
from pathlib import Path

from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "elastic_elastic.toml"


def solver(name):
    model, st, bx = build(load_scene(SCENE, overrides=[f'simulation.solver="{name}"']))
    sv = Solver(model, st, bx)
    sv.advance_to(0.05)
    return sv, len(bx)


def hide_walls(sv):
    """Walls reach no cell and no particle: every pass skips them."""
    w = sv.walls
    w.near[:] = False
    w.active = w.active[:0]


def per_step(sv, steps, repeats):
    dt = sv.choose_dt()
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(steps):
            sv.step(dt)
        out.append((time.perf_counter() - t) / steps)
    return statistics.median(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    for name in ("wcsph", "dfsph"):
        sv, nb = solver(name)
        full = per_step(sv, args.steps, args.repeats)
        share = ""
        if name == "dfsph":
            nl = sv.scheme.list
            share = (f", wall pairs {nl.bcount.sum() / max(nl.bcount.sum() + nl.count.sum(), 1):.1%}"
                     " of all pairs")
        hide_walls(sv)
        bare = per_step(sv, args.steps, args.repeats)
        n = sv.state.n
        print(f"{name}: {n} particles, {nb} wall particles: {1e3 * full:.3f} ms/step, without "
              f"the walls {1e3 * bare:.3f} ms/step: walls {1e3 * (full - bare):.3f} ms "
              f"({(full - bare) / full:.0%} of the step){share}", flush=True)


if __name__ == "__main__":
    main()
