"""WCSPH stays what it was: frames bit for bit equal to those of the solver before the
pressure-solver seam (issue 12), on three coarse scenes that together exercise every
effect of the step: fluid and walls (dam break), elastic and rigid bodies in contact
(rigid_elastic), heat, melting and refreezing with rigid-elastic joins (fig09).

The references in tests/golden/wcsph/ were written by tests/wcsph_reference.py on commit
2ca5c41 (the last commit before the seam) with NUMBA_NUM_THREADS=1 and an empty Numba
cache on an AMD EPYC (znver3) host; the test runs the same script the same way in a
child process. Numba compiles with fastmath for the host CPU, so another CPU model may
round differently: there the comparison is skipped and says so, rather than failing on
a rounding difference that is not a regression.
"""

import os
import subprocess
import sys

import llvmlite.binding as llvm
import numpy as np
import pytest

from wcsph_reference import CASES

REFERENCE_CPU = "znver3"


def _host_cpu():
    llvm.initialize_native_target()
    return llvm.get_host_cpu_name()


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    if _host_cpu() != REFERENCE_CPU:
        pytest.skip(f"references made on {REFERENCE_CPU}, this host is {_host_cpu()}")
    out = tmp_path_factory.mktemp("wcsph")
    env = dict(os.environ, NUMBA_NUM_THREADS="1", NUMBA_CACHE_DIR=str(out / "cache"))
    subprocess.run([sys.executable, "tests/wcsph_reference.py", str(out),
                    'simulation.solver="wcsph"'], env=env, check=True)
    return out


@pytest.mark.parametrize("name", [c[0] for c in CASES])
def test_wcsph_frames_bit_for_bit(frames, name):
    ref = np.load(f"tests/golden/wcsph/{name}.npz")
    got = np.load(frames / f"{name}.npz")
    assert sorted(got.files) == sorted(ref.files)
    for key in sorted(ref.files):
        a, b = got[key], ref[key]
        assert a.dtype == b.dtype and np.array_equal(a, b), (
            f"{name} {key}: max |diff| {np.abs(a.astype(float) - b).max():g}")
