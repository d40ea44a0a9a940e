"""Throughput of the solver with elastic bodies (issue: elastic bodies, Speed).

Three 40k scenes in one run, each in fresh subprocesses (see bench_fluid.py):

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

CASES = (
    ("elastic block in water", ROOT / "scenes" / "elastic_block_in_water.toml", 1.5),
    ("fully elastic block", ROOT / "benchmarks" / "elastic_block_40k.toml", 0.8),
    ("dam break (fluid only)", DAM_BREAK, None),
)


if __name__ == "__main__":
    compare(CASES)
