"""Outcomes of the paper's scenes at full scale, read from their frame files.

`make scenes` (or ``sphpipe run scenes/NAME.toml -o out/scenes/NAME``) writes
``out/scenes/NAME/NAME.h5``; this script reads the first and last frame of each paper
scene it finds and checks the outcome the coarse test of that scene asserts
(tests/test_fig*.py), with the same criterion, from what the frames carry (body_id,
phase, object_id, position). It prints one line per scene and exits 1 if an outcome
does not hold.

    .venv/bin/python benchmarks/paper_scenes.py [RUNS_FOLDER (default out/scenes)]
"""

import sys
from pathlib import Path

import h5py
import numpy as np

WAITING = 4


def frames(path):
    with h5py.File(path, "r") as f:
        names = sorted(f["frames"])
        read = lambda n: {k: f["frames"][n][k][()] for k in  # noqa: E731
                          ("position", "phase", "object_id", "body_id")}
        first, last = read(names[0]), read(names[-1])
        info = dict(particles=len(first["phase"]), frames=len(names),
                    time=float(f["frames"][names[-1]].attrs["time"]),
                    steps=int(f["frames"][names[-1]].attrs["step"]),
                    complete=bool(f.attrs["complete"]),
                    spacing=float(f.attrs["particle_spacing"]))
    return first, last, info


def bodies(fr, sel=None):
    sel = np.ones(len(fr["phase"]), bool) if sel is None else sel
    solid = sel & (fr["phase"] != 0) & (fr["phase"] != WAITING) & (fr["body_id"] >= 0)
    return set(fr["body_id"][solid].tolist())


def fig01_merge(a, b):
    n0, n1 = len(bodies(a)), len(bodies(b))
    liquid = float(np.mean(b["phase"] == 0))
    return f"{n0} bodies -> {n1}, liquid {liquid:.2f}", n0 == 2 and n1 == 1 and liquid == 0


def fig01_split(a, b):
    n0, n1 = len(bodies(a)), len(bodies(b))
    liquid = float(np.mean(b["phase"] == 0))
    low = float(b["position"][:, 2].min())
    return (f"{n0} body -> {n1}, liquid {liquid:.2f}, lowest particle {low:.3f} m",
            n0 == 1 and n1 == 2 and liquid == 0 and low < 0.02)


def fig09_melt_merge(a, b):
    solid = b["phase"] != 0
    kinds = sorted(set(b["phase"][solid].tolist()))
    n0, n1 = len(bodies(a)), len(bodies(b))
    return (f"{n0} bodies -> {n1}, all solid {bool(solid.all())}, phases in it {kinds}",
            n0 == 3 and n1 == 1 and bool(solid.all()) and kinds == [1, 2])


def fig10_moving_block(a, b):
    ids = {o: bodies(b, b["object_id"] == o) for o in range(1, 5)}
    grey = bodies(b, b["object_id"] == 0)
    solid = bool(np.all(b["phase"][b["object_id"] > 0] != 0))
    # each block's centre (x, y) within 3 cm of where it stood: not carried or shoved
    moved = max(float(np.abs(b["position"][b["object_id"] == o, :2].mean(axis=0)
                             - a["position"][a["object_id"] == o, :2].mean(axis=0)).max())
                for o in range(1, 5))
    ok = (solid and all(len(v) == 1 for v in ids.values()) and ids[1] == ids[2]
          and len(ids[1] | ids[3] | ids[4]) == 3 and not grey & (ids[1] | ids[3] | ids[4])
          and moved < 0.03)
    return (f"body ids of blocks 1-4: {[sorted(v) for v in ids.values()]}, grey "
            f"{sorted(grey)}; centres moved {moved * 100:.1f} cm at most"), ok


def fig11_bunny_melt(a, b):
    bunny = a["object_id"] == 0
    s0, s1 = (float(np.mean(fr["phase"][bunny] != 0)) for fr in (a, b))
    rigid = int(np.sum(b["phase"] == 2))
    return (f"bunny solid share {s0:.2f} -> {s1:.2f}, rigid particles left {rigid}",
            s0 == 1.0 and s1 == 0.0 and rigid == 0)


def _drop(fr):
    """The chocolate of fig12/13: the emitter's particles (ids after the objects')."""
    return fr["object_id"] == fr["object_id"].max()


def fig12_shell(a, b):
    d = _drop(b) & (b["phase"] != WAITING)
    x = b["position"][d]
    solid = b["phase"][d] != 0
    r = np.linalg.norm(x - x.mean(axis=0), axis=1)
    ratio = r[~solid].mean() / r[solid].mean()
    n = len(bodies(b, _drop(b)))
    poured = not np.any(b["phase"] == WAITING)
    return (f"poured {poured}, solid share {solid.mean():.2f}, liquid/solid mean radius "
            f"{ratio:.2f}, bodies {n}",
            poured and 0.3 < solid.mean() < 0.97 and ratio < 0.6 and n == 1)


def fig13_partial_shell(a, b, spacing):
    d = _drop(b) & (b["phase"] != WAITING)
    x = b["position"][d]
    solid = b["phase"][d] != 0
    lift = x[~solid, 2].mean() - x[solid, 2].mean()
    return (f"solid share {solid.mean():.2f}, liquid {lift / spacing:.2f} S above the solid",
            0.2 < solid.mean() < 0.9 and lift > 0.25 * spacing)


def fig14_chocolate_bunny(a, b):
    bunny = a["object_id"] == 0
    solid = int(np.sum(b["phase"][bunny] != 0))
    mine = bodies(b, bunny)
    coat = int(np.sum(~bunny & np.isin(b["body_id"], list(mine)) & (b["phase"] != 0)))
    n = int(bunny.sum())
    return (f"short dip: {solid}/{n} of the bunny solid, coating {coat} particles",
            solid >= 0.9 * n and coat >= 0.03 * n)


CHECKS = {f.__name__: f for f in (fig01_merge, fig01_split, fig09_melt_merge,
                                  fig10_moving_block, fig11_bunny_melt, fig12_shell,
                                  fig13_partial_shell, fig14_chocolate_bunny)}


def main(folder):
    bad = 0
    for name, check in CHECKS.items():
        path = Path(folder) / name / f"{name}.h5"
        if not path.exists():
            print(f"{name}: no run at {path}")
            continue
        try:
            a, b, info = frames(path)
        except OSError as e:  # HDF5 locks a file while a run writes it
            print(f"{name}: cannot read {path} ({e.strerror or e}; still being written?)")
            bad += 1
            continue
        args = (a, b, info["spacing"]) if name == "fig13_partial_shell" else (a, b)
        text, ok = check(*args)
        ok = ok and info["complete"]
        bad += not ok
        print(f"{name}: {info['particles']} particles, {info['steps']} steps to "
              f"{info['time']:.2f} s, complete {info['complete']}: {text} -> "
              f"{'as expected' if ok else 'NOT as expected'}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "out/scenes"))
