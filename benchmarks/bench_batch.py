"""Reconstruct and render 60 frames of a 40k-particle scene: Dask workers (sphpipe batch)
against today's `sphpipe run --workers` (issue 14).

The frame file is the dam break (scenes/dam_break.toml, 39,366 particles) simulated once
for 60 frames (``--set simulation.fps=300 --set simulation.duration=0.1967``: the first
0.2 s, so the frames have the scene's full particle count and surface size). Every case
starts from a copy of that file in a fresh folder, where the simulate stage is up to
date, so only reconstruct (60 meshes) and render (60 images at the scene's 1280 x 720,
and the movie) are timed, each as one command in a child process:

- ``run --workers 1``: meshes one after another (2 Numba threads), images one after
  another;
- ``run --workers 2``: meshes in 2 processes (1 thread each), images one after another;
- ``batch --workers 1``: one Dask worker (2 threads), a task per mesh and per image;
- ``batch --workers 2``: two Dask workers (1 thread each).

The cases run in turn, ``--repeats`` rounds (default 1); the median wall time per case
and the ratios are printed. The machine is shared: compare ratios within one run.

    .venv/bin/python benchmarks/bench_batch.py [--repeats 3] [--keep DIR]
"""

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenes" / "dam_break.toml"
SETS = ["--set", "simulation.fps=300", "--set", "simulation.duration=0.1967"]
CASES = {"run --workers 1": ["run", "--workers", "1"],
         "run --workers 2": ["run", "--workers", "2"],
         "batch --workers 1": ["batch", "--workers", "1"],
         "batch --workers 2": ["batch", "--workers", "2"]}


def sphpipe(args, env=None):
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "sphpipe.cli", *args], capture_output=True,
                       text=True, env=env)
    if r.returncode != 0:
        sys.exit(f"sphpipe {' '.join(args)} failed: {r.stderr.strip().splitlines()[-1:]}")
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--keep", default=None, help="folder to keep the frame file in")
    a = ap.parse_args()
    work = Path(a.keep or tempfile.mkdtemp(prefix="bench_batch_"))
    work.mkdir(parents=True, exist_ok=True)
    h5 = work / "dam_break.h5"
    if not h5.exists():
        print(f"simulating 60 frames of {SCENE.name} into {h5} ...", flush=True)
        s = sphpipe(["simulate", str(SCENE), "-o", str(h5), "--no-progress", *SETS])
        print(f"  {s:.0f} s")
    cores = os.cpu_count()
    print(f"{cores} cores; reconstruct + render 60 frames of 39,366 particles "
          f"(1280 x 720 images and the movie)")
    times = {c: [] for c in CASES}
    for rep in range(a.repeats):
        for case, args in CASES.items():
            out = work / f"case_{rep}_{args[0]}_{args[2]}"
            shutil.rmtree(out, ignore_errors=True)
            # the frame file where each command looks for it: up to date, not simulated
            where = out if args[0] == "run" else out / "dam_break"
            where.mkdir(parents=True)
            shutil.copy(h5, where / "dam_break.h5")
            cmd = [args[0], str(SCENE), "-o", str(out), *SETS, "--no-progress", *args[1:]]
            env = dict(os.environ)
            env.pop("NUMBA_NUM_THREADS", None)  # each command shares out the cores itself
            t = sphpipe(cmd, env)
            times[case].append(t)
            frames = len(list((out if args[0] == "run" else out / "dam_break")
                              .joinpath("png").glob("frame_*.png")))
            assert frames == 60, (case, frames)
            print(f"  round {rep + 1}: {case:18s} {t:7.1f} s", flush=True)
            shutil.rmtree(out)
    med = {c: statistics.median(v) for c, v in times.items()}
    base = med["run --workers 1"]
    print(f"\nmedian of {a.repeats} round(s), wall s for 60 frames (and per frame):")
    for c, t in med.items():
        print(f"  {c:18s} {t:7.1f} s  ({t / 60:.2f} s/frame)  {base / t:4.2f}x run --workers 1")
    print(f"Dask speed-up, 2 workers vs 1: {med['batch --workers 1'] / med['batch --workers 2']:.2f}x; "
          f"batch --workers 2 vs run --workers 2: "
          f"{med['run --workers 2'] / med['batch --workers 2']:.2f}x")
    if not a.keep:
        shutil.rmtree(work)


if __name__ == "__main__":
    main()
