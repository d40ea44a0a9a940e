"""How the incompressible solver scales with the particle count (issue 12).

The dam break of benchmarks/dam_break_splishsplash.toml (SPlisHSPlasH's DamBreakModel
geometry) at about 10k, 40k, 100k and 300k particles (``--scale``), each in a child
process with 2 Numba threads: simulated to ``--warm`` s first (the collapse under way),
then timed over ``--steps`` steps. Prints time per step, per simulated second, the
exponent of a log-log fit of time per step against N (target <= 1.05) and the child's
peak resident memory per particle.

    .venv/bin/python benchmarks/bench_scaling.py [--solver dfsph] [--steps 30] [--warm 0.1]
"""

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

SCENE = Path(__file__).resolve().parent / "dam_break_splishsplash.toml"
SCALES = (0.63, 1.0, 1.366, 1.97)   # 39,304 particles at scale 1

CHILD = r"""
import json, resource, sys, time
from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver
scene, solver, scale, warm, steps = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
loaded = load_scene(scene, scale=scale, overrides=[f'simulation.solver="{solver}"'])
model, st, bx = build(loaded)
sv = Solver(model, st, bx)
sv.advance_to(warm)
t0, s0 = sv.time, sv.steps
w0 = time.perf_counter()
for _ in range(steps):
    sv.step(sv.choose_dt())
wall = time.perf_counter() - w0
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print("RESULT " + json.dumps({"n": st.n, "walls": len(bx), "steps": steps, "wall": wall,
                              "sim": sv.time - t0, "rss": rss}))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--solver", default="dfsph")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--warm", type=float, default=0.1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--scales", type=float, nargs="*", default=SCALES)
    args = ap.parse_args()
    env = dict(os.environ, NUMBA_NUM_THREADS=str(args.threads))
    rows = []
    for s in args.scales:
        out = subprocess.run([sys.executable, "-c", CHILD, str(SCENE), args.solver, str(s),
                              str(args.warm), str(args.steps)], env=env, capture_output=True,
                             text=True)
        line = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")]
        if not line:
            print(f"scale {s}: failed: {out.stderr.strip().splitlines()[-1:]}")
            continue
        r = json.loads(line[0][7:])
        rows.append(r)
        print(f"N = {r['n']:>7}  walls {r['walls']:>7}  {1e3 * r['wall'] / r['steps']:8.1f} ms/step  "
              f"{r['wall'] / r['sim']:8.1f} s per simulated s  mean dt {r['sim'] / r['steps']:.2e} s  "
              f"peak memory {r['rss'] / r['n'] / 1024:.2f} KiB/particle", flush=True)
    if len(rows) >= 2:
        n = np.array([r["n"] for r in rows], dtype=float)
        t = np.array([r["wall"] / r["steps"] for r in rows])
        k = np.polyfit(np.log(n), np.log(t), 1)[0]
        print(f"log-log exponent of time per step against N: {k:.3f} (target <= 1.05)")


if __name__ == "__main__":
    main()
