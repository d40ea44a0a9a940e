"""docs/scene.md's third example, scenes/jelly_pool.toml (a newcomer's scene: a jelly cube
dropped into a warm pool over a hot plate), does what the page says: `sphpipe info`
shows the melt, and the default render shows the cube under the pool's surface."""

import json

import numpy as np
import pytest

from sphpipe.scene.docs import JELLY_EXAMPLE

SCALE = 0.5  # 1,580 particles, 80 of them jelly
SECONDS = 1.0  # the last jelly particle melted at 0.6 s (at full scale and at this one)
SUNK = 9  # frame 9, t = 0.3 s: the cube under the surface, 48 of its 80 particles elastic


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from sphpipe.scene import load_scene
    from sphpipe.sim.run import simulate

    out = tmp_path_factory.mktemp("jelly") / "jelly_pool.h5"
    loaded = load_scene(JELLY_EXAMPLE, scale=SCALE,
                        overrides=[f"simulation.duration={SECONDS}"])
    assert simulate(loaded, out).error is None
    return out


def test_info_shows_the_jelly_melt(run):
    """The summary's counts per material and phase: the jelly all elastic in the first
    frame, all liquid in the last; the water liquid throughout (exact counts, read
    independently from the file)."""
    import h5py

    from sphpipe.io.frames import info
    from sphpipe.phases import Phase

    d = info(run)
    with h5py.File(run, "r") as f:
        names = [str(n) for n in f.attrs["material_names"]]
        material = f["particles/material"][()]
    jelly = int(np.sum(material == names.index("jelly")))
    water = int(np.sum(material == names.index("water")))
    assert jelly > 50 and water > 500
    first, last = d["first"]["counts"], d["last"]["counts"]
    nothing = dict.fromkeys((p.name.lower() for p in Phase), 0)
    assert first["jelly"] == dict(nothing, elastic=jelly)
    assert last["jelly"] == dict(nothing, liquid=jelly)
    assert first["water"] == last["water"] == dict(nothing, liquid=water)
    json.dumps(d)  # --json prints this dict


def test_the_cube_under_the_surface_is_in_view_by_default(run, tmp_path):
    """Frame 9 (t = 0.3 s): the cube has sunk under the pool's surface. Rendered by
    material colour (the jelly's pink apart from the water's blue), the default
    (see-through: the pool translucent over a solid under its surface, its buried
    particles drawn) shows the jelly, --opaque hides it: pixels redder than blue,
    measured 1043 against 0 at 320 x 240; asserted over 500 against under 50."""
    pytest.importorskip("pyvista")
    import imageio.v3 as iio

    from sphpipe.render.images import render_meshes
    from sphpipe.surface.run import reconstruct_file

    meshes = tmp_path / "meshes"
    reconstruct_file(run, meshes, frames=str(SUNK))
    counts = {}
    for name, opts in (("default", {}), ("opaque", dict(see_through=False))):
        render_meshes(meshes, tmp_path / name, frames=str(SUNK), resolution=(320, 240),
                      color_by="material", **opts)
        img = iio.imread(tmp_path / name / f"frame_{SUNK:06d}.png")[..., :3].astype(float)
        counts[name] = int(np.sum(img[..., 0] > img[..., 2]))  # the jelly's hue
    assert counts["default"] > 500 and counts["opaque"] < 50, counts
