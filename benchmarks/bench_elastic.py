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

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_fluid import ROOT, SCENE as DAM_BREAK, measure  # noqa: E402

CASES = (
    ("elastic block in water", ROOT / "scenes" / "elastic_block_in_water.toml", 1.5),
    ("fully elastic block", ROOT / "benchmarks" / "elastic_block_40k.toml", 0.8),
    ("dam break (fluid only)", DAM_BREAK, None),
)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scale", type=float, default=1.0)
    args = ap.parse_args()
    print(f"threads: {os.environ.get('NUMBA_NUM_THREADS', 'all cores')} ({os.cpu_count()} cpus)")
    rates = {}
    for label, scene, target in CASES:
        n, nb, per_step, cold, warm = measure(scene, args.scale, args.steps, args.repeats)
        rates[label] = n / per_step / 1e6
        verdict = ("" if target is None else
                   f"  target {target:.1f}: {'met' if rates[label] >= target else 'MISSED'}")
        print(f"{label}: {n} particles + {nb} wall; {per_step * 1e3:.2f} ms/step; "
              f"{rates[label]:.2f} million particle-steps/s{verdict}; start-up cold "
              f"{cold:.1f} s, cached {warm:.1f} s")
    base = rates["dam break (fluid only)"]
    for label, rate in rates.items():
        print(f"  {label}: {rate / base:.2f} x the fluid-only rate")


if __name__ == "__main__":
    main()
