"""The paper's scenes on the shipped defaults (``auto``) on several checkouts of sphpipe,
alternating per scene: the "no slower" check of a refactor, or what a physics change
costs. Each run is a child process (2 Numba threads) with its checkout first on
PYTHONPATH and its own Numba cache, from t = 0 to ``--until`` seconds after one step
that compiles; it prints the path ``auto`` took, steps and wall seconds per 30 fps frame.
Warm each checkout's cache first (a short ``--until``), or the first scene pays the
compilation.

    git worktree add --detach /tmp/before REV
    .venv/bin/python benchmarks/paper_scenes_versions.py --until 0.1 \\
        --version before=/tmp/before --version now=. fig01_merge fig09_melt_merge
"""

import argparse
import json
import os
import subprocess
import sys

CHILD = r"""
import json, sys, time
from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver
scene, until = sys.argv[1], float(sys.argv[2])
model, st, bx = build(load_scene(scene))
sv = Solver(model, st, bx)
sv.prime()
sv.step(sv.choose_dt())  # compiles (or loads the cache)
t0, s0 = sv.time, sv.steps
w = time.perf_counter()
sv.advance_to(until)
print("RESULT " + json.dumps({"n": st.n, "steps": sv.steps - s0, "sim": sv.time - t0,
                              "wall": time.perf_counter() - w,
                              "path": f"{model.solver}+{model.elasticity}"}))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenes", nargs="+")
    ap.add_argument("--version", action="append", required=True, metavar="LABEL=PATH",
                    help="a checkout of sphpipe (repeat: the order they run in)")
    ap.add_argument("--until", type=float, default=0.1)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    versions = [v.split("=", 1) for v in args.version]
    for name in args.scenes:
        for label, root in versions:
            root = os.path.abspath(root)
            env = dict(os.environ, NUMBA_NUM_THREADS=str(args.threads), PYTHONPATH=root,
                       NUMBA_CACHE_DIR=os.path.join(root, ".numba_cache"))
            out = subprocess.run([sys.executable, "-c", CHILD,
                                  os.path.join(root, "scenes", f"{name}.toml"), str(args.until)],
                                 env=env, capture_output=True, text=True, cwd=root)
            line = [x for x in out.stdout.splitlines() if x.startswith("RESULT ")]
            if not line:
                print(f"{name:<22} {label:<10} failed: {out.stderr.strip()[-300:]}", flush=True)
                continue
            r = json.loads(line[0][7:])
            print(f"{name:<22} {label:<10} {r['path']:<16} {r['n']:>7} particles "
                  f"{r['steps']:>6} steps {r['wall']:8.2f} s {r['wall'] / (r['sim'] * 30):7.2f} "
                  "s/frame", flush=True)


if __name__ == "__main__":
    main()
