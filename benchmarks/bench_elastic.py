"""Throughput of the solver with elastic bodies (issue: elastic bodies, Speed), on both
elastic paths (issue 13): the scenes' own (``auto``: WCSPH with explicit elastic forces)
and ``dfsph`` with ``elasticity = "implicit"``. Each prints particle-steps per second
and wall seconds per simulated second (what a user waits for: the implicit path's steps
are dearer and longer).

Three 40k scenes, each on both paths, in one run, each in fresh subprocesses (see
bench_fluid.py):

- ``scenes/elastic_block_in_water.toml``: 32,000 fluid + 8,000 elastic particles
  (target: at least 1.5 million particle-steps per second on 2 cores);
- ``benchmarks/elastic_block_40k.toml``: one elastic block of 39,304 particles
  (target: at least 0.8 million);
- ``scenes/dam_break.toml``, fluid only, as the yardstick on the same machine state.

    NUMBA_NUM_THREADS=2 .venv/bin/python benchmarks/bench_elastic.py [--steps 100] [--repeats 3]

Particle-steps count every moving particle (fluid and elastic), not the walls. The
machine is shared and noisy: compare the ratios within one run and quote medians.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_fluid import ROOT, SCENE as DAM_BREAK, compare  # noqa: E402

IMPLICIT = ('simulation.solver="dfsph"', 'simulation.elasticity="implicit"')
CASES = (
    ("elastic block in water, explicit", ROOT / "scenes" / "elastic_block_in_water.toml", 1.5),
    ("elastic block in water, implicit", ROOT / "scenes" / "elastic_block_in_water.toml",
     None, IMPLICIT),
    ("fully elastic block, explicit", ROOT / "benchmarks" / "elastic_block_40k.toml", 0.8),
    ("fully elastic block, implicit", ROOT / "benchmarks" / "elastic_block_40k.toml", None,
     IMPLICIT),
    ("dam break (fluid only)", DAM_BREAK, None),
)


if __name__ == "__main__":
    compare(CASES)
