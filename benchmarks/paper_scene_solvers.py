"""The paper's scenes on the shipped defaults (``auto``; the path it takes is printed)
against ``wcsph`` (explicit elasticity) side by side in one invocation, and on any further ``--paths`` (``dfsph``,
``dfsph+implicit``, ``dfsph+corotated``...: solver+elasticity).

Each scene runs in a child process per solver (2 Numba threads) from t = 0 to ``--until``
seconds (the whole scene by default; the full-scale outcomes are checked by
benchmarks/paper_scenes.py on finished runs), and prints particles, steps, mean dt, what
bounded the step (dfsph), wall seconds, seconds per 30 fps frame and the ratio.

    .venv/bin/python benchmarks/paper_scene_solvers.py fig11_bunny_melt fig14_chocolate_bunny \\
        [--until 0.3] [--scale 1] [--threads 2] [--paths dfsph+implicit]
"""

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

SCENES = Path(__file__).resolve().parents[1] / "scenes"

CHILD = r"""
import collections, json, sys, time
from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver
scene, solver, scale, until = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
solver, _, elasticity = solver.partition("+")
overrides = [f'simulation.solver="{solver}"']
if elasticity:
    overrides.append(f'simulation.elasticity="{elasticity}"')
loaded = load_scene(scene, scale=scale, overrides=overrides)
until = min(until, loaded.scene.simulation.duration) if until > 0 else loaded.scene.simulation.duration
model, st, bx = build(loaded)
sv = Solver(model, st, bx)
sv.prime()
sv.step(sv.choose_dt())     # JIT
t0, s0 = sv.time, sv.steps
bounds = collections.Counter()
iters = []
es = getattr(sv.scheme, "elastic_solve", None)
def on_step(s):
    bounds.update([s.bound])
    if es is not None:
        iters.append(es.iterations)
w = time.perf_counter()
sv.advance_to(until, on_step=on_step)
wall = time.perf_counter() - w
sim = sv.time - t0
print("RESULT " + json.dumps({"n": st.n, "steps": sv.steps - s0, "sim": sim, "wall": wall,
                              "bounds": dict(bounds), "path": f"{model.solver}+{model.elasticity}",
                              "cg": sum(iters) / max(len(iters), 1)}))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenes", nargs="+")
    ap.add_argument("--until", type=float, default=0.0)
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--skip-auto", action="store_true",
                    help="leave out auto (where it is known to take wcsph's path)")
    ap.add_argument("--paths", nargs="*", default=[],
                    help="further solver[+elasticity] paths to run beside auto and wcsph")
    args = ap.parse_args()
    env = dict(os.environ, NUMBA_NUM_THREADS=str(args.threads))
    print(f"{'scene':<22} {'solver':<14} {'particles':>9} {'steps':>7} {'mean dt':>9} "
          f"{'wall s':>8} {'s/frame':>8} {'CG/step':>7}  bound (auto: the path it took)")
    for name in args.scenes:
        res = {}
        configs = ["wcsph"] + ([] if args.skip_auto else ["auto"]) + list(args.paths)
        for solver in configs:
            out = subprocess.run([sys.executable, "-c", CHILD, str(SCENES / f"{name}.toml"),
                                  solver, str(args.scale), str(args.until)], env=env,
                                 capture_output=True, text=True)
            line = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")]
            if not line:
                print(f"{name:<22} {solver:<14} failed: {out.stderr.strip().splitlines()[-1:]}")
                continue
            r = res[solver] = json.loads(line[0][7:])
            per_frame = r["wall"] / (r["sim"] * 30.0)
            bound = ", ".join(f"{k} {v / r['steps']:.0%}" for k, v in sorted(
                r["bounds"].items(), key=lambda kv: -kv[1]))
            path = f" ({r['path']})" if solver == "auto" else ""
            print(f"{name:<22} {solver:<14} {r['n']:>9} {r['steps']:>7} {r['sim'] / r['steps']:>9.2e} "
                  f"{r['wall']:>8.1f} {per_frame:>8.2f} {r['cg']:>7.1f}  {bound}{path}", flush=True)
        for other in configs[1:]:
            if other in res and "wcsph" in res:
                print(f"{name:<22} {other} / wcsph wall time: "
                      f"{res[other]['wall'] / res['wcsph']['wall']:.2f}x "
                      f"(speed-up {res['wcsph']['wall'] / res[other]['wall']:.2f}x)")


if __name__ == "__main__":
    main()
