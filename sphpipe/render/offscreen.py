"""VTK without a display: which window to use, and a probe that cannot crash us.

Measured on a bare Debian 12 machine with the PyPI ``vtk`` wheel (9.7): VTK's EGL
window on Mesa's software renderer (llvmpipe) works once ``libegl1`` and ``libgl1-mesa-dri`` are installed; ``libosmesa6`` with
``vtkOSOpenGLRenderWindow`` is the fallback. Without ``VTK_DEFAULT_OPENGL_WINDOW`` VTK
tries X first and prints a warning. A window that cannot be created is a segmentation
fault, not an exception, so we probe in a child process before rendering in ours.
"""

import os
import re
import subprocess
import sys

WINDOWS = ("vtkEGLRenderWindow", "vtkOSOpenGLRenderWindow")

_PROBE = r"""
import pyvista as pv
p = pv.Plotter(off_screen=True, window_size=(64, 48))
p.add_mesh(pv.Sphere())
img = p.screenshot(return_img=True)
p.close()
assert img.shape == (48, 64, 3) and img.min() < 200, "blank probe image"
print("ok")
"""


def _last_line(text):
    """The last line of a child's stderr without colour codes and VTK's log prefix."""
    lines = [re.sub(r"\x1b\[[0-9;]*m", "", ln).strip() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln]
    if not lines:
        return ""
    return re.split(r"(?:WARN|ERR|INFO)\| ", lines[-1])[-1][:160]


# windows that passed the probe in this process: a worker rendering one frame per task
# probes once, not at every task (2.5 s each, measured)
_PASSED = set()


class RenderUnavailable(RuntimeError):
    """No off-screen OpenGL window works here (str: one line for the user)."""


def configure(probe=True):
    """Choose the VTK window for this process and return its name.

    Keeps a ``VTK_DEFAULT_OPENGL_WINDOW`` the user set. Otherwise tries EGL, then OSMesa,
    each in a child process (``probe=False`` takes EGL untested). Raises RenderUnavailable
    with what to install when neither works.
    """
    chosen = os.environ.get("VTK_DEFAULT_OPENGL_WINDOW")
    candidates = (chosen,) if chosen else WINDOWS
    if not probe:
        os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = candidates[0]
        return candidates[0]
    errors = []
    for name in candidates:
        if name in _PASSED:
            os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = name
            return name
        env = dict(os.environ, VTK_DEFAULT_OPENGL_WINDOW=name)
        try:
            r = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                               text=True, timeout=120)
        except subprocess.TimeoutExpired:
            errors.append(f"{name}: timed out")
            continue
        if r.returncode == 0 and r.stdout.strip().endswith("ok"):
            os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = name
            _PASSED.add(name)
            return name
        errors.append(f"{name}: {_last_line(r.stderr) or f'exit code {r.returncode}'}")
    raise RenderUnavailable(
        "no off-screen OpenGL window works here (" + "; ".join(errors) + "); on Debian/Ubuntu "
        "install libegl1 libgl1-mesa-dri (or libosmesa6), or set VTK_DEFAULT_OPENGL_WINDOW")
