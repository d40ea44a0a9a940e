"""The registry of per-particle arrays (sim/registry.py, issue 29): on solvers that between
them have every effect and every elasticity path, each per-particle array reachable from
the solver is registered once by its class, in the index space it really is in; the
frames read their datasets through it; the checkpoint lists every registered array at the
path of its dataset. Coarse scenes (a few thousand particles), two steps each."""

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from sphpipe.scene import load_scene
from sphpipe.sim import checkpoint, registry
from sphpipe.sim.model import State, build
from sphpipe.sim.run import frame_data
from sphpipe.sim.solver import Solver

SCENES = Path(__file__).resolve().parents[1] / "scenes"

# scene, scale, overrides: together rigid and elastic bodies, melting and freezing, heat
# and the air's cooling, emitters, kinematic paths, surface tension, both solvers and
# every elasticity path
CASES = [
    ("fig09_melt_merge", 0.3, ()),
    ("fig10_moving_block", 0.3, ('simulation.elasticity="implicit"',)),
    ("fig01_merge", 0.3, ('simulation.elasticity="corotated"',)),
    ("fig12_shell", 0.3, ()),
    ("fig13_partial_shell", 0.3, ('simulation.solver="dfsph"',)),
    ("wax_ball_hot_plate", 0.4, ('simulation.elasticity="corotated"',)),
    ("rigid_bodies_in_water", 0.3, ()),
]


def shuffle_and_sort(sol, seed=0):
    """Put the state's carried arrays in a random order, then sort them by cell again:
    the particles of a cell come out in another order than before (the sort is stable)."""
    st = sol.state
    perm = np.random.default_rng(seed).permutation(st.n)
    for name in st.VEC + st.SCALAR:
        a = getattr(st, name)
        a[...] = a[:, perm] if a.ndim == 2 else a[perm]
    sol.sort()


def stepped(name, scale, overrides, steps=2):
    sol = Solver(*build(load_scene(SCENES / f"{name}.toml", scale=scale,
                                   overrides=list(overrides))))
    sol.prime()
    for _ in range(steps):
        sol.step(sol.choose_dt())
    return sol


@pytest.mark.parametrize("name,scale,overrides", CASES, ids=[c[0] for c in CASES])
def test_every_per_particle_array_is_registered_in_its_index_space(name, scale, overrides):
    sol = stepped(name, scale, overrides)
    st = sol.state
    found = registry.particle_arrays(sol, st.n)
    paths = [p for p, *_ in found]
    assert len(paths) == len(set(paths))
    # State's are every field, in the solver's order
    state = {p.rsplit("/", 1)[1] for p, order, _, _ in found if p.startswith("/state/")}
    assert state == set(State.FIELDS)
    # a pid-order array follows the particle, not the sort: after a shuffle of the solver
    # order and a sort back, the sort leaves the pid-order state and tables alone (the
    # sort's own pid -> index map and the step's scratch may change) and the state's
    # arrays still belong to the same particle ids
    kept = (registry.STATE, registry.TABLE)
    before = {p: a.copy() for p, order, kind, a in found
              if order == registry.PID and kind in kept}
    x_by_pid = st.in_output_order("x")
    order_before = st.pid.copy()
    shuffle_and_sort(sol)
    assert not np.array_equal(st.pid, order_before), "the shuffle changed the solver order"
    for p, order, kind, a in registry.particle_arrays(sol, st.n):
        if order == registry.PID and kind in kept:
            np.testing.assert_array_equal(a, before[p], err_msg=p)
    np.testing.assert_array_equal(st.in_output_order("x"), x_by_pid)


def test_an_unregistered_or_misplaced_array_is_named():
    sol = stepped("fig09_melt_merge", 0.3, ())
    n = sol.state.n
    sol.heat.stray = np.zeros(n)  # an effect's new per-particle array, not registered
    with pytest.raises(registry.RegistryError, match=r"Heat\.stray: a per-particle array"):
        registry.particle_arrays(sol, n)
    del sol.heat.stray
    # a carried array in the solver's order outside State would not be sorted
    cls = type(sol.heat)
    cls.PARTICLE_ARRAYS = {**cls.__dict__.get("PARTICLE_ARRAYS", {}),
                           "stray": (registry.SOLVER, registry.STATE)}
    try:
        sol.heat.stray = np.zeros(n)
        with pytest.raises(registry.RegistryError, match="outside State is not sorted"):
            registry.particle_arrays(sol, n)
    finally:
        del sol.heat.stray
        cls.PARTICLE_ARRAYS = {k: v for k, v in cls.PARTICLE_ARRAYS.items() if k != "stray"}


def test_frames_read_each_dataset_in_output_order():
    """The strain (pid order, the elastic effect's) and the temperature (solver order)
    reach the frame by particle id: shuffling the solver's order changes neither."""
    sol = stepped("fig09_melt_merge", 0.3, ())
    a = frame_data(sol)
    shuffle_and_sort(sol)
    b = frame_data(sol)
    for name in ("strain", "temperature", "position", "body_id"):
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_the_checkpoint_lists_every_registered_array_at_its_dataset(tmp_path):
    name, scale, overrides = CASES[0]
    loaded = load_scene(SCENES / f"{name}.toml", scale=scale, overrides=list(overrides))
    sol = stepped(name, scale, overrides)
    from sphpipe.sim.frame_stats import FrameStats

    path = tmp_path / "run.h5.ckpt"
    checkpoint.save(path, sol, FrameStats(sol), loaded, frame=1)
    with h5py.File(path, "r") as f:
        listed = json.loads(f.attrs["particle_arrays"])
        for p, (order, kind) in listed.items():
            assert isinstance(f[p], h5py.Dataset), p
            assert kind == registry.INDEX or sol.state.n in f[p].shape, p
        assert listed["/solver/state/x"] == ["solver", "state"]
        assert listed["/solver/elastic/eps_p"] == ["pid", "state"]
