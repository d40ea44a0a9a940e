"""What heat diffusion and phase change add to a step (issue: heat and phase change,
Speed: at most 25%), on the 40k bunny scene ``scenes/fig11_bunny_melt.toml``.

Times the scene as it is and the same scene without heat and phase change (the pool a
plain liquid, the bunny a plain rigid body of the same particles throughout), each in
fresh subprocesses (bench_fluid.measure), and prints both and the ratio. The bunny starts half in the pool, so the timed steps are
steps in which it melts (in the scene itself it falls in first).

    NUMBA_NUM_THREADS=2 .venv/bin/python benchmarks/bench_phase.py [--steps 100] [--repeats 3]
"""

import re
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_fluid import ROOT, compare  # noqa: E402

SCENE = ROOT / "scenes" / "fig11_bunny_melt.toml"


def without_heat(text):
    """The same scene with no heat or phase change: the pool a plain liquid and the bunny
    a plain rigid body of the same density (no melting or solidification points, no
    diffusion), and the mesh path made absolute (the copy lives in a temporary folder).
    Dropping only the melting points would not do: the pool's material is rigid below its
    solidification point, so the pool would become one rigid block."""
    text = re.sub(r"^(melting_point|solidification_point|diffusivity)\s*=.*$", "", text,
                  flags=re.M)
    text = text.replace('phase = "rigid"          # below the solidification point',
                        'phase = "liquid"')
    text = text.replace('[[objects]]\nname = "bunny"', '[materials.rigid_wax]\n'
                        'rest_density = 1000.0\ngas_constant = 400.0\nviscosity = 2.0\n'
                        'phase = "rigid"\n\n[[objects]]\nname = "bunny"')
    text = re.sub(r'(name = "bunny"\nshape = "mesh"\nfile = "[^"]*"\nmaterial = )"wax"',
                  r'\1"rigid_wax"', text)
    assert 'material = "rigid_wax"' in text and 'phase = "liquid"' in text
    return text.replace('file = "../assets/', f'file = "{ROOT / "assets"}/')


def submerged(text):
    """The bunny placed half into the pool from the start (the timed steps are the first
    few hundred, while it melts), the mesh path made absolute."""
    text = text.replace("translate = [0.151, 0.135, 0.207]", "translate = [0.151, 0.135, 0.127]")
    assert "0.127]" in text
    return text.replace('file = "../assets/', f'file = "{ROOT / "assets"}/')


if __name__ == "__main__":
    tmp = Path(tempfile.mkdtemp(prefix="sphpipe-bench-"))
    text = submerged(SCENE.read_text(encoding="utf-8"))
    hot = tmp / "fig11_submerged.toml"
    hot.write_text(text, encoding="utf-8")
    plain = tmp / "fig11_submerged_without_heat.toml"
    plain.write_text(without_heat(text), encoding="utf-8")
    # the cold run goes through a few heat and phase steps, so that their code is
    # compiled before the timed runs
    rates = compare((("with heat and phase change", hot, None),
                     ("without (same particles)", plain, None)), cold_steps=300)
    added = rates["without (same particles)"] / rates["with heat and phase change"] - 1.0
    print(f"heat and phase change add {added * 100:.1f}% to a step (target: at most 25%)")
