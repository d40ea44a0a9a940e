"""The registry of per-particle arrays, in either index space.

Two index spaces hold per-particle arrays:

- the solver's order (``SOLVER``): the cell-sorted order of :class:`~sphpipe.sim.model.State`,
  which the sort (sim/neighbours/sort.py) permutes every step;
- particle-id order (``PID``): the solids' and the effects' own arrays, indexed by the stable
  id ``State.pid`` (the order written to disk), reached from the solver order through the
  sort's ``where``.

Every class whose objects hold per-particle arrays names each of them once, in its
``PARTICLE_ARRAYS``: ``{attribute: (order, kind)}``, ``order`` one of the two (or ``ANY``:
a constant, or a solver's vectors in its caller's order) and ``kind``

- ``STATE``: carried from step to step (a resume needs it);
- ``TABLE``: fixed for the run, or changed only by an event (a phase change, a bond edit);
- ``SCRATCH``: rewritten in a step before it is read there;
- ``INDEX``: a list of particle ids or solver indices, of any length (the elastic ones, a
  solve's rows), which is per-particle only when it happens to hold all of them.

State's entries come from ``State.FIELDS`` ("carried" is STATE, "derived" is SCRATCH).
:func:`particle_arrays` walks a solver's object tree and returns every registered array
where it lives; it raises :class:`RegistryError` for a per-particle array no class
registers, and for a carried array in the solver's order outside ``State`` (the sort would
not permute it). So the registry is what

- the sort relies on: every carried solver-order array is one of State's, which it permutes;
- the frames read: io/frames.FRAME_SOURCES names registered arrays, and :func:`in_output_order`
  reorders each by its registered order;
- the checkpoint lists: sim/checkpoint.py writes :func:`listing` beside the tree, so a
  reader with h5py knows which datasets are per-particle and in which order;
- tests/test_registry.py checks on solvers of every effect and elasticity path.
"""

import numpy as np

from ..io.tree import fields, is_model

SOLVER, PID, ANY = "solver", "pid", "any"
STATE, TABLE, SCRATCH, INDEX = "state", "table", "scratch", "index"


class RegistryError(TypeError):
    """A per-particle array that no class registers, or one registered wrongly."""


def spec_of(cls):
    """{attribute: (order, kind)} of a class, its bases' entries included."""
    out = {}
    for base in reversed(cls.__mro__):
        out.update(base.__dict__.get("PARTICLE_ARRAYS", {}))
    return out


def _per_particle(value, n):
    """An array with an axis of one entry per particle, the first or the last: (N,),
    (c, N), (N, c), (3, 3, N)."""
    return (isinstance(value, np.ndarray) and value.ndim >= 1
            and (value.shape[0] == n or value.shape[-1] == n))


def particle_arrays(root, n, prefix="", strict=True):
    """[(path, order, kind, array)] of every registered per-particle array (N = ``n``)
    reachable from ``root`` (a Solver), each once, at the path the checkpoint's tree
    (io/tree.py) stores it under ``prefix``: members depth first in attribute order, an
    array or object two places share at its first. RegistryError names an unregistered
    per-particle array, a registered name that holds something other than a per-particle
    array (an empty array or None: not in use), and a carried solver-order array outside
    State; with ``strict`` False an unregistered array is passed over instead (the
    checkpoint's listing: a run is not stopped for a missing entry, which
    tests/test_registry.py catches)."""
    from .model import State

    found, seen = [], set()

    def visit(path, obj):
        if id(obj) in seen or is_model(obj):
            return
        if isinstance(obj, (list, tuple)):
            seen.add(id(obj))
            for i, v in enumerate(obj):
                visit(f"{path}/{i}", v)
            return
        if isinstance(obj, dict):
            seen.add(id(obj))
            for k, v in obj.items():
                visit(f"{path}/{k}", v)
            return
        if type(obj).__module__.split(".")[0] != "sphpipe" or isinstance(obj, type):
            return
        seen.add(id(obj))
        cls = type(obj)
        spec = spec_of(cls)
        members = fields(obj)
        for name in spec:
            if name not in members:
                raise RegistryError(f"{cls.__qualname__}.{name} is registered but missing")
        for name, value in members.items():
            where = f"{path}/{name}"
            if not isinstance(value, np.ndarray):
                if name in spec and value is not None:
                    raise RegistryError(f"{cls.__qualname__}.{name} is registered but holds "
                                        f"{type(value).__name__}")
                visit(where, value)
                continue
            if name not in spec:
                if strict and _per_particle(value, n):
                    raise RegistryError(f"{cls.__qualname__}.{name}: a per-particle array "
                                        f"{value.shape} that no PARTICLE_ARRAYS registers "
                                        "(sim/registry.py)")
                continue
            order, kind = spec[name]
            if kind == INDEX:
                if value.ndim != 1 or value.dtype.kind not in "iu":
                    raise RegistryError(f"{cls.__qualname__}.{name} is registered as an "
                                        f"index list but holds {value.dtype} {value.shape}")
            elif not (_per_particle(value, n) or value.size == 0):
                raise RegistryError(f"{cls.__qualname__}.{name} is registered but holds a "
                                    f"{value.shape} array, not one per particle")
            if order == SOLVER and kind == STATE and cls is not State:
                raise RegistryError(f"{cls.__qualname__}.{name}: a carried array in the "
                                    "solver's order outside State is not sorted")
            if id(value) not in seen and value.size:  # an empty one is not in use
                seen.add(id(value))
                found.append((where, order, kind, value))

    visit(prefix, root)
    return found


def listing(root, n, prefix=""):
    """{path: [order, kind]} of :func:`particle_arrays`, not strict (the checkpoint's table)."""
    return {path: [order, kind]
            for path, order, kind, _ in particle_arrays(root, n, prefix, strict=False)}


def in_output_order(state, owner, name, array):
    """A copy of ``array``, attribute ``name`` of ``owner`` (an object holding registered
    arrays), in output (pid) order: solver-order arrays are reordered by ``state.pid``,
    vectors (3, N) come back as (N, 3); pid-order arrays are copied as they are."""
    order, _ = spec_of(type(owner))[name]
    if order == PID:
        return np.array(array, copy=True)
    return by_pid(state.pid, array)


def by_pid(pid, arr):
    """A copy of a solver-order array ``arr`` in pid order (``pid`` the state's, by solver
    index); vectors (3, N) come back as (N, 3)."""
    if arr.ndim == 2:
        out = np.empty((arr.shape[1], arr.shape[0]), dtype=arr.dtype)
        out[pid] = arr.T
    else:
        out = np.empty_like(arr)
        out[pid] = arr
    return out
