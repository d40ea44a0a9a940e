"""Checkpoints as data (sim/checkpoint.py, io/tree.py): plain HDF5 that h5py reads with
every array named, no pickled object, resumed bit for bit by building the solver from the
stored scene and reading each stored value into it by name; a checkpoint naming a class
that is not part of a solver, or lacking a name the solver has, is refused with one line
and nothing it names is run. The CLI's kill-and-resume runs are in test_resume.py."""

import h5py
import numpy as np
import pytest

from sphpipe.scene.load import load_scene
from sphpipe.sim import checkpoint
from sphpipe.sim.frame_stats import FrameStats
from sphpipe.sim.model import State, build
from sphpipe.sim.solver import Solver
from test_resume import SCENE

DFSPH = ['simulation.solver="dfsph"']


def _run(tmp_path, overrides=(), until=0.04):
    scene = tmp_path / "mixed.toml"
    scene.write_text(SCENE, encoding="utf-8")
    loaded = load_scene(scene, scale=0.6, overrides=overrides)
    sol = Solver(*build(loaded))
    sol.prime()
    stats = FrameStats(sol)
    sol.advance_to(until, on_step=stats.add)
    return sol, stats, loaded


@pytest.mark.parametrize("overrides", [(), DFSPH], ids=["wcsph", "dfsph"])
def test_a_checkpoint_is_plain_hdf5_and_resumes_bit_for_bit(tmp_path, overrides):
    sol, stats, loaded = _run(tmp_path, overrides)
    path = tmp_path / "run.h5.ckpt"
    checkpoint.save(path, sol, stats, loaded, 2)
    with h5py.File(path, "r") as f:
        datasets = {}
        f.visititems(lambda k, v: datasets.__setitem__(k, v)
                     if isinstance(v, h5py.Dataset) else None)
        # every registered particle array under its own name, in solver order
        for name in State.FIELDS:
            assert np.array_equal(f[f"solver/state/{name}"][()], getattr(sol.state, name))
        # the solids' pid-order arrays and the effects' state by name
        assert np.array_equal(f["solver/bodies/bonds/x0"][()], sol.bodies.bonds.x0)
        assert np.array_equal(f["solver/elastic/eps_p"][()], sol.elastic.eps_p)
        assert f["solver/heat"].attrs["pending"] == sol.heat.pending
        # nothing opaque: numbers and booleans only, no byte blob (a pickle is one)
        kinds = {v.dtype.kind for v in datasets.values()}
        assert kinds <= set("fiub"), kinds
        assert not any(v.dtype == np.uint8 and v.size > 64 for v in datasets.values())
    again, stats2, loaded2, frame, mid = checkpoint.load(path)
    assert (frame, mid, loaded2.text) == (2, False, loaded.text)
    for s, st in ((sol, stats), (again, stats2)):
        s.advance_to(0.08, on_step=st.add)
    assert sol.steps == again.steps
    for name in State.FIELDS:
        assert np.array_equal(getattr(sol.state, name), getattr(again.state, name)), name
    assert np.array_equal(sol.elastic.strain, again.elastic.strain)
    assert stats.attrs() == stats2.attrs()


def _one_line(excinfo):
    text = str(excinfo.value)
    assert "\n" not in text and "Traceback" not in text
    return text


def test_a_checkpoint_naming_a_foreign_class_is_refused_and_nothing_runs(tmp_path):
    sol, stats, loaded = _run(tmp_path, until=0.01)
    path = tmp_path / "run.h5.ckpt"
    for cls in ("os.system", "subprocess.Popen", "sphpipe.cli.main"):
        checkpoint.save(path, sol, stats, loaded, 1)
        with h5py.File(path, "r+") as f:
            f["solver/heat"].attrs["__class__"] = cls
        with pytest.raises(checkpoint.CheckpointError) as e:
            checkpoint.load(path)
        assert f"/solver/heat names class '{cls}', which is not part of a sphpipe solver" \
            in _one_line(e)


def test_a_checkpoint_lacking_a_name_or_of_the_pickle_format_is_refused(tmp_path):
    sol, stats, loaded = _run(tmp_path, until=0.01)
    path = tmp_path / "run.h5.ckpt"
    checkpoint.save(path, sol, stats, loaded, 1)
    with h5py.File(path, "r+") as f:
        del f["solver/elastic/eps_p"]
    with pytest.raises(checkpoint.CheckpointError) as e:
        checkpoint.load(path)
    assert "/solver/elastic has no 'eps_p' (written by a version without it)" in _one_line(e)
    checkpoint.save(path, sol, stats, loaded, 1)
    with h5py.File(path, "r+") as f:
        f.attrs["format_version"] = 1
    with pytest.raises(checkpoint.CheckpointError) as e:
        checkpoint.load(path)
    assert "format_version 1 (a pickle of the solver" in _one_line(e)
