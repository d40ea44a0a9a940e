"""Reference side of the dam-break benchmark: SPlisHSPlasH 2.19 (PyPI ``pysplishsplash``).

``run_splishsplash(method, duration=0.5, threads=2, workdir=None)`` runs SPlisHSPlasH on
the geometry of its own ``data/Scenes/DamBreakModel.json`` (shipped with the package under
``<venv>/bin/data/Scenes``) and returns what it measured as a dict.

    .venv/bin/python benchmarks/splishsplash_dambreak.py --method dfsph --duration 0.5 --threads 2

Geometry (that of DamBreakModel.json, only the particle radius differs: 0.025 there):
  * a 1 m cube of water, FluidBlock [-0.5,0,-0.5]..[0.5,1,0.5] translated by (-1.45, 0.05, 0),
    regular sampling (denseMode 0), particle radius 0.0144 m, spacing 0.0288 m: 34^3 = 39,304
    particles, density0 1000, "Standard" viscosity 0.01 (the shipped scene's material);
  * a closed box 4 x 3 x 1.5 m (the package's UnitBox.obj scaled, translated by (0, 1.5, 0):
    floor at y = 0, water against the x = -2 wall), walls as volume maps
    (boundaryHandlingMethod 2, Bender et al. 2019, map resolution 40 x 30 x 15);
  * gravity (0, -9.81, 0); simulated until TimeManager time >= ``duration``.

Solver settings (``method``):
  * "dfsph": simulationMethod 4, CFL (cflMethod 1) with factor 1 and maxTimeStepSize 0.005
    (the shipped scene's values), maxError 0.05 %, maxErrorV 0.1 %, divergence solver on,
    min/max iterations 2/100;
  * "wcsph": simulationMethod 0, stiffness 50000, exponent 7, fixed time step 5e-4, CFL off.

No output: partio/VTK/state exports off, no GUI, no boundary cache. SPlisHSPlasH still writes
its log to ``<workdir>/out/log``; without a ``workdir`` that lives in a temporary folder that
is removed afterwards.

Measurement: SPlisHSPlasH runs in a child Python process (OMP_NUM_THREADS = ``threads``; its
global state stays out of the caller). The child drives the simulation one step at a time
(``SimulatorBase.timeStepNoGUI``) and times only those calls (``wall_s``); scene loading,
particle sampling and volume-map generation are ``setup_s``. The pip build is single
precision (float32 positions and time).

LD_PRELOAD note: on Debian, ``import pysplishsplash`` (or its first use) segfaults unless the
system ``libGLdispatch.so.0`` is preloaded (the wheel bundles its own copy); it is set in the
child's environment only (``apt-get install -y libglvnd0`` if the library is missing).
"""

import argparse
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

TAG = "SPLISHSPLASH_RESULT "
GLDISPATCH = ["/usr/lib/x86_64-linux-gnu/libGLdispatch.so.0", "/usr/lib64/libGLdispatch.so.0",
              "/usr/lib/libGLdispatch.so.0", "/usr/lib/aarch64-linux-gnu/libGLdispatch.so.0"]

METHODS = {
    "dfsph": {"simulationMethod": 4, "timeStepSize": 0.005, "cflMethod": 1, "cflFactor": 1,
              "cflMaxTimeStepSize": 0.005,
              "DFSPH": {"minIterations": 2, "maxIterations": 100, "maxError": 0.05,
                        "maxIterationsV": 100, "maxErrorV": 0.1, "enableDivergenceSolver": True}},
    "wcsph": {"simulationMethod": 0, "timeStepSize": 5e-4, "cflMethod": 0,
              "WCSPH": {"stiffness": 50000, "exponent": 7}},
}


def scene(method, box_obj):
    """The scene as SPlisHSPlasH JSON (a dict); ``box_obj``: path of the package's UnitBox.obj."""
    config = {"particleRadius": 0.0144, "gravitation": [0, -9.81, 0], "boundaryHandlingMethod": 2,
              "enablePartioExport": False, "enableVTKExport": False, "enableStateExport": False,
              "enableRigidBodyExport": False, "enableRigidBodyVTKExport": False,
              **METHODS[method]}
    return {
        "Configuration": config,
        "Materials": [{"id": "Fluid", "density0": 1000, "viscosityMethod": 1,
                       "Standard viscosity": {"viscosity": 0.01}}],
        "RigidBodies": [{"geometryFile": box_obj, "translation": [0, 1.5, 0],
                         "rotationAxis": [1, 0, 0], "rotationAngle": 0, "scale": [4, 3, 1.5],
                         "isDynamic": False, "isWall": True, "mapInvert": True,
                         "mapThickness": 0.0, "mapResolution": [40, 30, 15]}],
        "FluidBlocks": [{"id": "Fluid", "denseMode": 0, "start": [-0.5, 0.0, -0.5],
                         "end": [0.5, 1.0, 0.5], "translation": [-1.45, 0.05, 0.0],
                         "scale": [1, 1, 1]}],
    }


def run_splishsplash(method, duration=0.5, threads=2, workdir=None):
    """Run the dam break in SPlisHSPlasH and return the measured figures.

    Keys: method, threads, duration, version, particles, steps, sim_time (seconds reached),
    wall_s (time stepping only), setup_s (loading, sampling, volume maps), wall_per_sim_s,
    mean_dt, min_dt, max_dt, mean_density_iterations and mean_divergence_iterations (DFSPH,
    else None), mean_density_error (None: not exposed, see _child), mean_compression, and
    settings (the values SPlisHSPlasH actually uses, read back from it).
    Raises RuntimeError if pysplishsplash is missing or the child fails.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {sorted(METHODS)}, not {method!r}")
    if importlib.util.find_spec("pysplishsplash") is None:
        raise RuntimeError("pysplishsplash is not installed: pip install 'pysplishsplash>=2.19' "
                           "(or pip install -e '.[bench]')")
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    lib = next((p for p in GLDISPATCH if os.path.exists(p)), None)
    if lib:
        env["LD_PRELOAD"] = " ".join(filter(None, [lib, os.environ.get("LD_PRELOAD")]))
    tmp = None if workdir else tempfile.mkdtemp(prefix="splishsplash_")
    try:
        out = subprocess.run([sys.executable, os.path.abspath(__file__), "--child", "--method",
                              method, "--duration", repr(float(duration)),
                              "--workdir", os.path.abspath(workdir or tmp)],
                             env=env, capture_output=True, text=True)
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    for line in reversed(out.stdout.splitlines()):
        if line.startswith(TAG):
            return {"threads": threads, **json.loads(line[len(TAG):])}
    tail = (out.stderr.strip() or out.stdout.strip()).splitlines()[-1:] or ["no output"]
    hint = "" if lib else " (no libGLdispatch.so.0 to preload: apt-get install -y libglvnd0)"
    raise RuntimeError(f"SPlisHSPlasH child failed (exit {out.returncode}): {tail[0]}{hint}")


def _child(method, duration, workdir):
    """Runs inside the child process: set up, step, measure; returns the result dict."""
    import numpy as np
    import pysplishsplash as sph
    from importlib.metadata import version

    box_obj = os.path.join(os.path.dirname(sys.executable), "data", "models", "UnitBox.obj")
    os.makedirs(workdir, exist_ok=True)
    scene_file = os.path.join(workdir, f"dambreak_{method}.json")
    with open(scene_file, "w") as f:
        json.dump(scene(method, box_obj), f, indent=1)

    t0 = time.perf_counter()
    base = sph.Exec.SimulatorBase()
    base.init(sceneFile=scene_file, useCache=False, outputDir=os.path.join(workdir, "out"),
              initialPause=False, useGui=False, stopAt=duration)
    base.initSimulation()
    # runSimulation() first does the deferred init (volume maps, neighbourhood sort), then steps
    # until stopAt. With the clock set past stopAt it returns after the init without a step;
    # the clock is then reset and the steps are driven from here.
    tm = sph.TimeManager.getCurrent()
    tm.setTime(duration + 1.0)
    base.runSimulation()
    tm.setTime(0.0)
    base.setValueFloat(base.STOP_AT, -1.0)
    setup_s = time.perf_counter() - t0

    sim = sph.Simulation.getCurrent()
    fluid, ts = sim.getFluidModel(0), sim.getTimeStep()
    n, rho0 = fluid.numActiveParticles(), fluid.getDensity0()
    dfsph = isinstance(ts, sph.TimeStepDFSPH)
    wall, dts, iters, iters_v, compression = 0.0, [], [], [], []
    t = tm.getTime()
    while t < duration - 0.01 * tm.getTimeStepSize():
        s = time.perf_counter()
        base.timeStepNoGUI()
        wall += time.perf_counter() - s
        t_new = tm.getTime()
        dts.append(t_new - t)
        t = t_new
        if dfsph:
            iters.append(ts.getNumIterations())
            iters_v.append(ts.getValueUInt(sph.TimeStepDFSPH.SOLVER_ITERATIONS_V))
        # SPH density (volume-map boundary included) computed at the start of this step, i.e.
        # of the state the previous step reached; the buffer is longer than n (emitter reserve).
        rho = np.frombuffer(fluid.getFieldBuffer("density"), dtype=np.float32)[:n]
        compression.append(float(np.maximum(rho / rho0 - 1.0, 0.0).mean()))

    # the settings SPlisHSPlasH actually uses, read back (a typo in a JSON key is ignored by it)
    T = sph.TimeStepDFSPH if dfsph else sph.TimeStepWCSPH
    if dfsph:
        settings = {"maxError": ts.getValueFloat(T.MAX_ERROR),
                    "maxErrorV": ts.getValueFloat(T.MAX_ERROR_V),
                    "enableDivergenceSolver": ts.getValueBool(T.USE_DIVERGENCE_SOLVER),
                    "cflFactor": sim.getValueFloat(sim.CFL_FACTOR),
                    "cflMaxTimeStepSize": sim.getValueFloat(sim.CFL_MAX_TIMESTEPSIZE)}
    else:
        settings = {"stiffness": ts.getValueFloat(T.STIFFNESS),
                    "exponent": ts.getValueFloat(T.EXPONENT)}
    settings.update(simulationMethod=sim.getSimulationMethod(),
                    cflMethod=sim.getValueInt(sim.CFL_METHOD),
                    boundaryHandlingMethod=int(sim.getBoundaryHandlingMethod()),
                    particleRadius=sim.getParticleRadius(),
                    gravitation=[float(g) for g in sim.getVec3ValueReal(sim.GRAVITATION)])
    steps = len(dts)
    return {
        "method": method, "duration": duration, "version": version("pysplishsplash"),
        "particles": n, "steps": steps, "sim_time": t, "wall_s": wall, "setup_s": setup_s,
        "wall_per_sim_s": wall / t if t > 0 else None,
        "mean_dt": t / steps if steps else None,
        "min_dt": min(dts, default=None), "max_dt": max(dts, default=None),
        "mean_density_iterations": float(np.mean(iters)) if iters else None,
        "mean_divergence_iterations": float(np.mean(iters_v)) if iters_v else None,
        # DFSPH's average density error is a local variable of TimeStepDFSPH::pressureSolve in
        # 2.19: neither the C++ class nor the bindings expose it (only the iteration counts).
        "mean_density_error": None,
        # Instead, measured on the state: mean over steps of mean_i max(rho_i/rho0 - 1, 0).
        "mean_compression": float(np.mean(compression)) if compression else None,
        "settings": settings,
    }


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--method", choices=sorted(METHODS), default="dfsph")
    p.add_argument("--duration", type=float, default=0.5, help="simulated seconds")
    p.add_argument("--threads", type=int, default=2, help="OMP_NUM_THREADS of the run")
    p.add_argument("--workdir", default=None, help="keep scene and log here (default: temporary)")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.child:
        result = _child(a.method, a.duration, a.workdir)
        print(TAG + json.dumps(result, default=float), flush=True)  # numpy scalars
        os._exit(0)  # skip SPlisHSPlasH's teardown (timing dumps, destructors) at exit
    try:
        print(json.dumps(run_splishsplash(a.method, a.duration, a.threads, a.workdir)))
    except (RuntimeError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
