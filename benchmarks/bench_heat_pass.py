"""One heat pass over the step's pair list against the same pass walking the cells
(issue 12: one traversal serves every pass of the incompressible step).

scenes/fig11_bunny_melt.toml (liquid, a rigid bunny, walls with a heat source) at the
given scale, primed on dfsph: the median of 15 heat rate evaluations (sim/heat.py's
heat_rates over dfsph's pair list, heat_rates_cells as wcsph walks) at the same
positions, in one run so the ratio is fair on a noisy machine.

    NUMBA_NUM_THREADS=2 .venv/bin/python benchmarks/bench_heat_pass.py [--scale 1.0]
"""

import argparse
import statistics
import time
from pathlib import Path

from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "fig11_bunny_melt.toml"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    model, st, bx = build(load_scene(SCENE, scale=args.scale))
    sol = Solver(model, st, bx)
    sol.prime()
    heat = sol.heat
    heat.apply_sources(st, 0.0)
    times = {}
    for name, on_list in (("pair list", True), ("cell walk", False)):
        args = (st, sol.walls, sol.grid, sol.sorter.cell_start, 0.0, 0.0, sol.scheme.pair_list,
                on_list)
        heat._euler(*args)  # compile
        ts = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            heat._euler(*args)
            ts.append(time.perf_counter() - t0)
        times[name] = statistics.median(ts)
    print(f"{st.n} particles, {bx.shape[0]} wall particles, scale {args.scale}")
    for name, t in times.items():
        print(f"  heat pass, {name}: {t * 1e3:.2f} ms")
    print(f"  pair list / cell walk: {times['pair list'] / times['cell walk']:.2f}")


if __name__ == "__main__":
    main()
