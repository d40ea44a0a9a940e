"""The WCSPH regression's cases, the per-frame quantities compared, their tolerances
and the writer of the references (tests/test_wcsph_regression.py says how the tolerances
were measured):

    python tests/wcsph_reference.py            # rewrite tests/golden/wcsph/<case>.json
    python tests/wcsph_reference.py diff [--nudge 1e-12] [--seed 0] [--permute SEED]
        [--case NAME ...] [KEY=VALUE ...]       # how far a variant moves, per tolerance

``diff`` runs the cases (overrides as in ``sphpipe simulate --set``; ``--nudge``
multiplies every initial position by 1 + nudge * U(-1, 1); ``--permute`` numbers the
particles in a random order, which reorders every sum) and prints, per quantity, the
largest |got - reference| over the frames and its ratio to the tolerance.

SPH is chaotic per particle, so nothing per particle is kept: per frame, over every
particle that is not boundary (fluid fixed outside an open tank counts as boundary):
total kinetic energy, mean density and temperature, particles per phase and the number
of solid bodies; of the liquid: its centre of mass, mean velocity, kinetic energy, mean
temperature, and the 99th percentiles of x (the front) and of z (the top); of each
solid object that is not fixed (its particles by object id, so also where they melted):
centre of mass, mean velocity, kinetic energy, mean temperature, the mean von Mises
strain of its elastic particles, and its largest rigid body's rotation angle and
|omega|.
"""

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from sphpipe.phases import BOUNDARY, ELASTIC, LIQUID, RIGID
from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "golden" / "wcsph"

# (scene, scale, duration, overrides). fig09 as it was when these cases were chosen
# (it was retuned since, with a shorter heating and surface tension on its wax).
FIG09_AS_IT_WAS = ("materials.rigid_wax.surface_tension=0",
                   "materials.elastic_wax.surface_tension=0",
                   "heat_sources.heated_ground.schedule=[[0.0, 0.4]]",
                   "heat_sources.cooling.schedule=[[0.4, 100.0]]")
CASES = [("dam_break", 0.4, 0.1, ()), ("rigid_elastic", 0.5, 0.1, ()),
         ("fig09_melt_merge", 0.25, 0.3, FIG09_AS_IT_WAS)]

# Absolute tolerance by the last part of a quantity's name (the test module's docstring
# has the measured round-off and real changes behind each).
TOLERANCES = {
    "com_x": 1e-8, "com_y": 1e-8, "com_z": 1e-8,   # m
    "front_x": 1e-7, "top_z": 1e-7,                # m (a percentile: a few particles)
    "vel_x": 1e-6, "vel_y": 1e-6, "vel_z": 1e-6,   # m/s
    "kinetic_energy": 1e-7,                        # J
    "mean_density": 1e-4,                          # kg/m^3
    "mean_temperature": 1e-5,                      # K
    "mean_strain": 1e-8,                           # -
    "angle": 1e-8,                                 # rad
    "omega": 1e-5,                                 # rad/s
    "liquid": 0, "elastic": 0, "rigid": 0, "boundary": 0, "bodies": 0,  # counts
}


def tolerance(quantity):
    return TOLERANCES[quantity.rsplit("/", 1)[-1]]


def _centre(x, m):
    return (x * m).sum(axis=1) / m.sum()


def frame_quantities(solver, names, fixed):
    """The compared quantities of the solver's current state: {name: float or int}."""
    st = solver.state
    live = st.phase != BOUNDARY
    m = st.mass
    ke = 0.5 * m * (st.v ** 2).sum(axis=0)
    bid = st.body_id[live]
    q = {"kinetic_energy": float(ke[live].sum()),
         "mean_density": float(st.rho[live].mean()),
         "mean_temperature": float(st.temperature[live].mean()),
         "count/liquid": int((st.phase == LIQUID).sum()),
         "count/elastic": int((st.phase == ELASTIC).sum()),
         "count/rigid": int((st.phase == RIGID).sum()),
         "count/boundary": int((~live).sum()),
         "bodies": int(len(np.unique(bid[bid >= 0])))}
    liq = st.phase == LIQUID
    if liq.any():
        c, u = _centre(st.x[:, liq], m[liq]), _centre(st.v[:, liq], m[liq])
        for a, ax in enumerate("xyz"):
            q[f"liquid/com_{ax}"] = float(c[a])
            q[f"liquid/vel_{ax}"] = float(u[a])
        q.update({"liquid/front_x": float(np.percentile(st.x[0, liq], 99)),
                  "liquid/top_z": float(np.percentile(st.x[2, liq], 99)),
                  "liquid/kinetic_energy": float(ke[liq].sum()),
                  "liquid/mean_temperature": float(st.temperature[liq].mean())})
    strain = solver.elastic.strain  # by pid
    for oid, name in enumerate(names):
        sel = (st.object_id == oid) & live
        if name is None or fixed[oid] or not sel.any():
            continue
        c, u = _centre(st.x[:, sel], m[sel]), _centre(st.v[:, sel], m[sel])
        for a, ax in enumerate("xyz"):
            q[f"{name}/com_{ax}"] = float(c[a])
            q[f"{name}/vel_{ax}"] = float(u[a])
        q[f"{name}/kinetic_energy"] = float(ke[sel].sum())
        q[f"{name}/mean_temperature"] = float(st.temperature[sel].mean())
        el = sel & (st.phase == ELASTIC)
        if el.any():
            q[f"{name}/mean_strain"] = float(strain[st.pid[el]].mean())
    # each object's largest rigid body (body indices follow the particle numbering)
    rb = solver.rigid
    obj_of_pid = st.in_output_order("object_id")
    largest = {}
    for b in range(rb.count):
        members = np.flatnonzero(rb.body_of_pid == b)
        if len(members) and not fixed[obj_of_pid[members[0]]]:
            oid = int(obj_of_pid[members[0]])
            rank = (len(members), -float(rb.com[0, b]))  # a tie: the leftmost
            if oid not in largest or rank > largest[oid][0]:
                largest[oid] = (rank, b)
    for oid, (_, b) in sorted(largest.items()):
        key = f"{names[oid] or 'liquid'}/rigid"
        q[f"{key}/angle"] = 2.0 * float(np.arccos(min(1.0, abs(rb.quat[0, b]))))
        q[f"{key}/omega"] = float(np.sqrt((rb.omega[:, b] ** 2).sum()))
    return q


def _permute(state, seed):
    """Number the particles in a random order (pid stays 0..N-1 in state order): the
    same scene, every sum over particles taken in another order."""
    p = np.random.default_rng(seed).permutation(state.n)
    for name in state.FIELDS:
        a = getattr(state, name)
        a[...] = a[:, p] if a.ndim == 2 else a[p]
    state.pid[:] = np.arange(state.n)


def run(name, overrides=(), nudge=0.0, seed=0, permute=None):
    """Run case ``name`` (on wcsph) with ``overrides``; returns {"particles", "frames":
    [{"t", "steps", quantities...}]}. ``nudge``, ``seed``, ``permute``: the round-off
    probes of ``diff`` (module docstring)."""
    _, scale, duration, as_it_was = {c[0]: c for c in CASES}[name]
    loaded = load_scene(ROOT / "scenes" / f"{name}.toml", scale=scale,
                        overrides=[f"simulation.duration={duration}",
                                   'simulation.solver="wcsph"', *as_it_was, *overrides])
    model, state, bx = build(loaded)
    if permute is not None:
        _permute(state, permute)
    if nudge:
        rng = np.random.default_rng(seed)
        state.x *= 1.0 + nudge * rng.uniform(-1.0, 1.0, state.x.shape)
    solver = Solver(model, state, bx)
    objs = loaded.scene.objects
    names = [o.name if loaded.scene.materials[o.material].phase != "liquid" else None
             for o in objs]
    fixed = [o.fixed for o in objs]
    sim = loaded.scene.simulation
    solver.prime()
    frames = []
    for k in range(sim.frame_count):
        if k:
            solver.advance_to(k / sim.fps)
        frames.append({"t": solver.time, "steps": solver.steps,
                       **frame_quantities(solver, names, fixed)})
    return {"particles": int(state.n), "frames": frames}


def compare(name, got, ref):
    """Every quantity of ``got`` against ``ref`` (run()'s dicts): a list of (quantity,
    message) for each one out of its tolerance, the message one line naming case, frame,
    quantity, got, expected and tolerance."""
    bad = []
    if got["particles"] != ref["particles"]:
        bad.append(("particles", f"{name}: {got['particles']} particles, expected "
                                 f"{ref['particles']}"))
    if len(got["frames"]) != len(ref["frames"]):
        bad.append(("frames", f"{name}: {len(got['frames'])} frames, expected "
                              f"{len(ref['frames'])}"))
    for k, (g, r) in enumerate(zip(got["frames"], ref["frames"])):
        for key in sorted((g.keys() | r.keys()) - {"t", "steps"}):
            where = f"{name} frame {k} (t = {r.get('t', 0.0):.4f} s) {key}"
            if key not in g or key not in r:
                bad.append((key, f"{where}: got {g.get(key, 'none')}, expected "
                                 f"{r.get(key, 'none')}"))
                continue
            tol = tolerance(key)
            if not abs(g[key] - r[key]) <= tol:
                d = abs(g[key] - r[key])
                bad.append((key, f"{where}: got {g[key]!r}, expected {r[key]!r}, "
                                 f"|diff| {d:.3g} > tolerance {tol:g}"))
    return bad


def _commit():
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def write(out_dir=GOLDEN):
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, scale, duration, as_it_was in CASES:
        res = run(name)
        doc = {"case": name, "scale": scale, "duration": duration,
               "overrides": ['simulation.solver="wcsph"', *as_it_was],
               "made_on_commit": _commit(), **res}
        (out_dir / f"{name}.json").write_text(json.dumps(doc, indent=1) + "\n")
        print(f"{name}: {len(res['frames'])} frames, "
              f"{res['frames'][-1]['steps']} steps")


def diff(argv):
    ap = argparse.ArgumentParser(prog="wcsph_reference.py diff")
    ap.add_argument("--nudge", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--permute", type=int, default=None)
    ap.add_argument("--case", action="append")
    ap.add_argument("overrides", nargs="*")
    a = ap.parse_args(argv)
    for name in a.case or [c[0] for c in CASES]:
        ref = json.loads((GOLDEN / f"{name}.json").read_text())
        t0 = time.perf_counter()
        got = run(name, a.overrides, a.nudge, a.seed, a.permute)
        print(f"== {name} ({time.perf_counter() - t0:.1f} s, steps "
              f"{got['frames'][-1]['steps']} vs {ref['frames'][-1]['steps']})")
        keys = sorted(set().union(*ref["frames"]) - {"t", "steps"})
        for key in keys:
            d = [abs(g[key] - r[key]) if key in g and key in r
                 else (0.0 if key not in g and key not in r else np.inf)
                 for g, r in zip(got["frames"], ref["frames"])]
            tol = tolerance(key)
            ratio = max(d) / tol if tol else (0.0 if max(d) == 0 else np.inf)
            print(f"  {key:36s} max|diff| {max(d):9.2e}  tol {tol:7.0e}  "
                  f"ratio {ratio:9.2e}")
        print(f"  mismatches: {len(compare(name, got, ref))}")


if __name__ == "__main__":
    if sys.argv[1:2] == ["diff"]:
        diff(sys.argv[2:])
    else:
        write(*sys.argv[1:])
