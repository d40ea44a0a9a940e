"""Throughput of the solver with rigid bodies in fluid (issue: rigid bodies, Speed).

``scenes/rigid_bodies_in_water.toml``: 32,000 fluid particles and six rigid bodies of
6,163 particles (target: at least 2.5 million particle-steps per second on 2 cores),
next to the fluid-only dam break as the yardstick of the same run (see bench_fluid.py).

    NUMBA_NUM_THREADS=2 .venv/bin/python benchmarks/bench_rigid.py [--steps 100] [--repeats 3]

Particle-steps count every moving particle (fluid and rigid), not the walls. The machine
is shared and noisy: compare the ratio within one run and quote medians.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_fluid import ROOT, SCENE as DAM_BREAK, compare  # noqa: E402

CASES = (
    ("rigid bodies in water", ROOT / "scenes" / "rigid_bodies_in_water.toml", 2.5),
    ("dam break (fluid only)", DAM_BREAK, None),
)


if __name__ == "__main__":
    compare(CASES)
