"""The batch's progress line in words (sphpipe.batch.progress.describe) for known states
of its runs: the run furthest on, its stage and how far that stage is, and how many runs
are running, done, waiting and failed."""

import types

import pytest

from sphpipe.batch import Point
from sphpipe.batch.engine import _Run
from sphpipe.batch.progress import describe, stage_progress, units

FRAMES = 61


def _run(name, stage="simulate", ticks=0, sim_frames=None, pending=0, pngs=None):
    r = _Run(point=Point(name=name, scene="s.toml"), folder=name, loaded=None, frames=FRAMES,
             stage=stage, pending=pending, ticks=ticks, sim_frames=sim_frames)
    if pngs is not None:
        r.plan = types.SimpleNamespace(pngs=[f"frame_{k:06d}.png" for k in range(pngs)])
    return r


def test_a_run_counts_a_simulation_a_surface_and_an_image_per_frame_and_a_movie():
    assert units(FRAMES) == 124 == _run("a").units


def test_the_simulation_furthest_on_is_named_with_its_frames():
    runs = [_run("a", "done", ticks=124), _run("b", sim_frames=20, pending=1),
            _run("c", sim_frames=35, pending=1),
            _run("d", pending=1)]  # its task sent, not started by the cluster yet
    assert describe(runs) == ("run 3/4 (c): simulating, 35/61 frames written; "
                              "2 running, 1 done, 1 waiting")


def test_a_later_stage_is_further_on_than_any_simulation():
    runs = [_run("a", sim_frames=60, pending=1),
            _run("b", "render", ticks=1 + FRAMES + 10, pending=4, pngs=FRAMES),
            _run("c", "reconstruct", ticks=1 + 50, pending=2)]
    assert describe(runs) == "run 2/3 (b): rendering, 10/61 images done; 3 running"
    assert stage_progress(runs[2]) == (50, FRAMES)
    assert describe(runs[2:]) == "run 1/1 (c): reconstructing, 50/61 surfaces done; 1 running"


@pytest.mark.parametrize("run, words", [
    (_run("m", "movie", ticks=1 + 2 * FRAMES, pending=1), "making the movie"),
    # a frame whose surface was damaged has no image: the images' total is the plan's
    (_run("r", "render", ticks=1 + FRAMES, pending=59, pngs=59), "rendering, 0/59 images done"),
    # the simulation's task came back (its unit counted): every frame written
    (_run("s", ticks=1), "simulating, 61/61 frames written"),
    # its first news, as it starts: frame 0 written
    (_run("t", ticks=0, sim_frames=1, pending=1), "simulating, 1/61 frames written"),
])
def test_each_stage_in_words(run, words):
    assert describe([run]) == f"run 1/1 ({run.point.name}): {words}; 1 running"


def test_without_a_run_going_only_the_totals():
    runs = [_run("a", "done", ticks=124), _run("b", "failed", ticks=124), _run("c", pending=1),
            _run("d", "done", ticks=124)]
    assert describe(runs) == "2 done, 1 waiting, 1 failed"
    assert describe(runs[:2] + runs[3:]) == "2 done, 1 failed"
