"""What a scene will cost before anything is allocated: particle, wall-particle and grid
counts from the scene's numbers alone, their memory, and a refusal (one line, with the
estimate and the machine's memory) when it exceeds what this machine has.

A spacing of 1e-3 m in a modest box ran 38 s and died writing its frame file; a 1 km
sphere asked for 7 PiB while its bounding box was being sampled, and a 1e6 m container
for 137 GiB of wall particles (issue 18). Counts are upper bounds (an object's bounding
box, full emitter discs), so a scene that fits is never refused by them.

Bytes per item, measured (README, "scaling": peak memory of the dam break from 9k to
314k particles rises by about 2.6 KiB per particle with its walls; a solid particle's
bond table holds 44 slots of about 140 bytes) and rounded up: 4 KiB per particle plus
8 KiB per particle that can be solid, 512 bytes per wall particle, 48 bytes per grid
cell, and 400 MiB for the interpreter, Numba and the libraries.

``SPHPIPE_MEMORY_LIMIT`` (bytes, or with a K, M, G or T suffix) caps what counts as the
machine's memory, e.g. a batch job's share of a node; otherwise it is the physical
memory or the cgroup limit, whichever is less.
"""

import math
import os

import numpy as np

PER_PARTICLE = 4096
PER_SOLID = 8192
PER_WALL = 512
PER_CELL = 48
BASELINE = 400 * 2 ** 20


def available_memory():
    """Bytes this process may use: SPHPIPE_MEMORY_LIMIT, else min(physical, cgroup)."""
    text = os.environ.get("SPHPIPE_MEMORY_LIMIT", "").strip()
    if text:
        unit = {"K": 2 ** 10, "M": 2 ** 20, "G": 2 ** 30, "T": 2 ** 40}.get(text[-1].upper(), 1)
        try:
            return float(text[:-1] if unit > 1 else text) * unit
        except ValueError:
            pass
    mem = float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(path) as fh:
                v = fh.read().strip()
            if v.isdigit():
                mem = min(mem, float(v))
        except OSError:
            pass
    return mem


def estimate(scene, bounds, pad_layers):
    """Counts and bytes of a scene: a dict with particles, solids (particles that can be
    solid), walls, cells and bytes. ``bounds``: (lo, hi) of each object (its bounding
    box), ``pad_layers``: wall layers (boundary.wall_layers). Pure arithmetic on floats,
    so absurd inputs give inf, never an allocation."""
    sim = scene.simulation
    # numpy scalars throughout: they overflow to inf, where Python floats raise
    s = np.float64(sim.particle_spacing)
    h = np.float64(sim.smoothing_ratio) * s
    lo = np.array(scene.container.min, dtype=np.float64)
    hi = np.array(scene.container.max, dtype=np.float64)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        site = s ** 3
        particles = solids = 0.0
        for obj, b in zip(scene.objects, bounds):
            # lattice sites in the bounding box, one more per axis for the ends
            ext = np.maximum(np.asarray(b[1]) - np.asarray(b[0]), 0.0)
            count = np.prod(ext / s + 1.0)
            particles += count
            mat = scene.materials.get(obj.material)
            if mat is not None and (mat.phase != "liquid" or mat.melting_point is not None):
                solids += count
        for em in scene.emitters:
            disc = (2.0 * np.float64(em.radius) / s + 1.0) ** 2
            speed = np.float64(np.linalg.norm(em.velocity))
            layers = np.float64(em.stop - em.start) * speed / s + 1.0 if speed > 0 else 1.0
            particles += disc * layers
            mat = scene.materials.get(em.material)
            if mat is not None and mat.melting_point is not None:
                solids += disc * layers
        t = pad_layers * s
        outer = np.prod(hi - lo + 2.0 * t)
        walls = max((outer - np.prod(hi - lo)) / site, 0.0)
        pad = (pad_layers + 1) * s
        ext = hi - lo + 2.0 * pad
        if scene.container.open_top:
            ext[2] += hi[2] - lo[2]
        cells = float(np.prod(np.ceil(ext / h)))
        total = (BASELINE + PER_PARTICLE * particles + PER_SOLID * solids + PER_WALL * walls
                 + PER_CELL * cells)
    return {"particles": particles, "solids": solids, "walls": walls, "cells": cells,
            "bytes": float(total) if math.isfinite(total) else math.inf}


def _size(b):
    if not math.isfinite(b):
        return "more bytes than a float holds"
    for unit, k in (("TiB", 40), ("GiB", 30), ("MiB", 20)):
        if b >= 2 ** k:
            return f"{b / 2 ** k:.3g} {unit}"
    return f"{b / 2 ** 10:.3g} KiB"


def refusal(scene, bounds, pad_layers):
    """None when the scene fits this machine's memory, else the reason (one line)."""
    e = estimate(scene, bounds, pad_layers)
    have = available_memory()
    if e["bytes"] <= have:
        return None
    return (f"the scene needs about {_size(e['bytes'])} ({e['particles']:.3g} particles, "
            f"{e['walls']:.3g} wall particles, {e['cells']:.3g} grid cells) and this machine "
            f"has {_size(have)}; make simulation.particle_spacing larger (or --scale "
            f"smaller) or the container smaller")
