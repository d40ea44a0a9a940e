"""What heat diffusion and phase change add to a step (issue: heat and phase change,
Speed: at most 25%), on the 40k bunny scene ``scenes/fig11_bunny_melt.toml``.

Times the scene as it is and the same scene with its melting and solidification points
and diffusion constant removed (no heat pass, no phase pass, the bunny a rigid body of
the same particles throughout), each in fresh subprocesses (bench_fluid.measure), and
prints both and the ratio. Phase changes happen in the first steps too: the bunny's
surface starts melting as soon as it touches the hot pool.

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
    """The scene text without melting/solidification points and diffusivity, and with
    the mesh path made absolute (the copy lives in a temporary folder)."""
    text = re.sub(r"^(melting_point|solidification_point|diffusivity)\s*=.*$", "", text,
                  flags=re.M)
    return text.replace('file = "../assets/', f'file = "{ROOT / "assets"}/')


if __name__ == "__main__":
    tmp = Path(tempfile.mkdtemp(prefix="sphpipe-bench-"))
    plain = tmp / "fig11_without_heat.toml"
    plain.write_text(without_heat(SCENE.read_text(encoding="utf-8")), encoding="utf-8")
    rates = compare((("with heat and phase change", SCENE, None),
                     ("without (same particles)", plain, None)))
    added = rates["without (same particles)"] / rates["with heat and phase change"] - 1.0
    print(f"heat and phase change add {added * 100:.1f}% to a step (target: at most 25%)")
