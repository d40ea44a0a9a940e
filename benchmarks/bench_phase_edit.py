"""What one phase-change edit costs (issue: heat and phase change, "cheap enough to run
every step"), on the 40k bunny scene with the bunny half in the pool (bench_phase.py).

After 150 steps it times, median of ``--repeats``: a whole step; the reclassification
after an edit done as a full recomputation (every particle's volume, gradients, force
factors; ElasticForces.refresh without ``changed``); and done locally around 20 solid
particles and their bond partners (what PhaseChange.step passes). Rigid membership does
not change in these calls, so neither rebuilds the rigid bodies.

    NUMBA_NUM_THREADS=2 .venv/bin/python benchmarks/bench_phase_edit.py [--repeats 7]
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_phase import SCENE, submerged  # noqa: E402

from sphpipe.scene import load_scene  # noqa: E402
from sphpipe.sim.solids.bonds import partners  # noqa: E402
from sphpipe.sim.model import build  # noqa: E402
from sphpipe.sim.solver import Solver  # noqa: E402


def median_ms(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def main(repeats):
    path = Path(tempfile.mkdtemp(prefix="sphpipe-bench-")) / "bunny_submerged.toml"
    path.write_text(submerged(SCENE.read_text(encoding="utf-8")), encoding="utf-8")
    model, st, bx = build(load_scene(path))
    sol = Solver(model, st, bx)
    for _ in range(150):
        sol.step(sol.choose_dt())
    E = sol.elastic
    b = E.bonds
    near = partners(b.offsets, b.nbr, b.active,
                    np.flatnonzero(sol.bodies.is_solid)[:20].astype(np.int64))

    def reclassify(changed=None):  # what Solver.change_phase does after a bond edit
        sol.bodies.set_masks(st.in_output_order("phase"))
        E.refresh(changed)
        sol.recount_bodies()

    reclassify(near)  # compiled before timing
    step = median_ms(lambda: sol.step(sol.choose_dt()), repeats)
    full = median_ms(lambda: reclassify(), repeats)
    local = median_ms(lambda: reclassify(near), repeats)
    print(f"{st.n} particles, {len(b.nbr)} bond slots; an edit around "
          f"{len(np.unique(near))} particles")
    print(f"step {step:.1f} ms; reclassify full {full:.1f} ms ({full / step:.0%} of a step), "
          f"local {local:.1f} ms ({local / step:.0%} of a step)")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    main(ap.parse_args().repeats)
