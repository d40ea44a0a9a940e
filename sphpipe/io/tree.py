"""An object tree as plain HDF5: arrays as datasets, numbers and strings as attributes,
objects, lists and dicts as groups, each named by its attribute name or key.

What the checkpoint (sim/checkpoint.py) stores of a solver: every array of every effect
under ``/solver/<effect>/<name>``, readable by h5py, ParaView's HDF5 reader or any other
tool, and read back without executing anything the file names. Reading goes *into* a
freshly built object tree (the solver built from the same scene): each stored value
replaces the fresh one of the same name, an object's class must be one the caller allows
(a class is never imported or constructed from a name in the file: an allowed class is
looked up in the caller's table and instantiated without its constructor), and a name the
fresh tree has but the file lacks is refused with one line.

Encoding of a group's members
-----------------------------
- ``numpy.ndarray`` -> a dataset of the same dtype and shape (no object arrays).
- ``bool``, ``int``, ``float``, ``str`` and NumPy scalars -> an attribute, with its type
  in attribute ``type:<name>`` (``bool``, ``int``, ``float``, ``str`` or a NumPy dtype).
- ``None`` -> attribute ``none:<name>``.
- a value already written elsewhere in the tree (an array or object two effects share)
  -> attribute ``ref:<name>`` holding the path of its first place.
- ``list``, ``tuple`` -> a group with attributes ``__kind__`` = list/tuple and
  ``__length__``; items named ``0``, ``1``, ...
- ``dict`` (str keys) -> a group with ``__kind__`` = dict and ``__keys__`` (JSON, in order).
- an object of a ``sphpipe`` class -> a group with ``__kind__`` = object and ``__class__``
  (module.qualname), one member per attribute (``__dict__`` and ``__slots__``).
- a method bound to an object of the tree (a callable one effect hands another) ->
  attribute ``method:<name>`` holding the path of that object; read back, the fresh
  tree's method is bound to the object read there (no name from the file is looked up).
- a frozen dataclass (the frozen model: materials, constants, scene) -> attribute
  ``model:<name>`` only: it is rebuilt from the scene, and the fresh tree's is kept.
- an attribute the object's class lists in ``TRANSIENT`` -> nothing (rebuilt on use).
"""

import dataclasses
import json
import types

import numpy as np

# a group's own attributes (the members' names never begin with two underscores and end
# with two: no attribute of the tree's objects is named so)
KIND, CLASS, LENGTH, KEYS = "__kind__", "__class__", "__length__", "__keys__"


class TreeError(ValueError):
    """A stored tree that does not fit the fresh one (one line, without the file name)."""


def is_model(value):
    """Whether ``value`` is part of the frozen model (a frozen dataclass instance)."""
    return (dataclasses.is_dataclass(value) and not isinstance(value, type)
            and value.__dataclass_params__.frozen)


def fields(obj):
    """An object's attributes by name: its ``__dict__`` and every ``__slots__`` entry set,
    less those its class names ``TRANSIENT`` (a handle to a library's object, such as a
    sparse factor, that the object rebuilds from its stored data when it needs it)."""
    out = dict(getattr(obj, "__dict__", {}))
    for cls in type(obj).__mro__:
        for name in getattr(cls, "__slots__", ()):
            if name not in out and hasattr(obj, name):
                out[name] = getattr(obj, name)
    for name in getattr(type(obj), "TRANSIENT", ()):
        out.pop(name, None)
    return out


def class_name(cls):
    return f"{cls.__module__}.{cls.__qualname__}"


def _is_tree_object(value):
    return type(value).__module__.split(".")[0] == "sphpipe" and not isinstance(value, type)


def classes_in(root):
    """{module.qualname: class} of every sphpipe object reachable from ``root``."""
    found, seen, todo = {}, set(), [root]
    while todo:
        o = todo.pop()
        if id(o) in seen or is_model(o):
            continue
        seen.add(id(o))
        if isinstance(o, (list, tuple)):
            todo.extend(o)
        elif isinstance(o, dict):
            todo.extend(o.values())
        elif _is_tree_object(o):
            found[class_name(type(o))] = type(o)
            todo.extend(fields(o).values())
    return found


_SCALARS = (bool, int, float, str)


class _Writer:
    def __init__(self):
        self.seen = {}  # id(value) -> path of its first place
        self.keep = []  # the values seen (so that no id is reused while writing)
        self.methods = []  # (group, name, owner): bound methods, written once all are placed

    def member(self, g, name, value):
        path = f"{g.name.rstrip('/')}/{name}"
        if is_model(value):
            g.attrs[f"model:{name}"] = True
            return
        if value is None:
            g.attrs[f"none:{name}"] = True
            return
        if isinstance(value, _SCALARS) or isinstance(value, np.generic):
            g.attrs[name] = value
            g.attrs[f"type:{name}"] = (f"numpy:{value.dtype.str}" if isinstance(value, np.generic)
                                       else type(value).__name__)
            return
        if isinstance(value, types.MethodType) and _is_tree_object(value.__self__):
            self.methods.append((g, name, value.__self__))
            return
        if id(value) in self.seen:
            g.attrs[f"ref:{name}"] = self.seen[id(value)]
            return
        self.seen[id(value)] = path
        self.keep.append(value)
        if isinstance(value, np.ndarray):
            if value.dtype.hasobject:
                raise TypeError(f"{path}: an object array cannot be stored")
            g.create_dataset(name, data=value)
        elif isinstance(value, (list, tuple)):
            sub = g.create_group(name)
            sub.attrs[KIND] = type(value).__name__
            sub.attrs[LENGTH] = len(value)
            for i, item in enumerate(value):
                self.member(sub, str(i), item)
        elif isinstance(value, dict):
            if not all(isinstance(k, str) and k and "/" not in k and ":" not in k
                       for k in value):
                raise TypeError(f"{path}: dict keys must be plain strings")
            sub = g.create_group(name)
            sub.attrs[KIND] = "dict"
            sub.attrs[KEYS] = json.dumps(list(value))
            for k, item in value.items():
                self.member(sub, k, item)
        elif _is_tree_object(value):
            sub = g.create_group(name)
            sub.attrs[KIND] = "object"
            sub.attrs[CLASS] = class_name(type(value))
            for k, item in fields(value).items():
                self.member(sub, k, item)
        else:
            raise TypeError(f"{path}: {type(value).__name__} cannot be stored in a tree")


def write(group, name, value):
    """Write ``value`` (an object tree) as member ``name`` of the h5py ``group``."""
    w = _Writer()
    w.member(group, name, value)
    for g, key, owner in w.methods:
        if id(owner) not in w.seen:
            raise TypeError(f"{g.name}/{key}: a method of an object outside the tree")
        g.attrs[f"method:{key}"] = w.seen[id(owner)]


def _scalar(value, kind):
    if kind == "bool":
        return bool(value)
    if kind == "int":
        return int(value)
    if kind == "float":
        return float(value)
    if kind == "str":
        return str(value)
    if kind.startswith("numpy:"):
        return np.dtype(kind[6:]).type(value)
    raise TreeError(f"unknown scalar type {kind!r}")


class _Reader:
    def __init__(self, allowed):
        self.allowed = allowed  # {module.qualname: class}
        self.placed = {}        # path -> the value read there
        self.links = []         # (container, key, path): references to fill in last
        self.pending = []       # (container, key, _Pending): tuples holding references

    def names(self, g):
        """Members of group ``g`` by name: ('data', dataset/group) or ('attr', kind)."""
        out = {}
        for k in g:
            out[k] = "node"
        for k in g.attrs:
            if k in (KIND, CLASS, LENGTH, KEYS) or k.startswith("type:"):
                continue
            out[k.split(":", 1)[1] if ":" in k else k] = k
        return out

    def value(self, g, name, how, fresh):
        """The value of member ``name`` of ``g`` (``how``: 'node' or its attribute name),
        read into ``fresh`` where it is an object or container of the same shape."""
        if how == "node":
            node = g[name]
            if not hasattr(node, "keys"):  # a dataset
                arr = node[()]
                if isinstance(fresh, np.ndarray) and fresh.dtype != arr.dtype:
                    raise TreeError(f"{node.name} is {arr.dtype}, this version keeps "
                                    f"{fresh.dtype}")
                out = np.asarray(arr)
                self.placed[node.name] = out
                return out
            return self.group(node, fresh)
        if how.startswith("none:"):
            return None
        if how.startswith("model:"):
            if not is_model(fresh):
                raise TreeError(f"{g.name.rstrip('/')}/{name}: the model has no such part")
            return fresh
        if how.startswith("ref:"):
            return _Link(str(g.attrs[how]))
        if how.startswith("method:"):
            if not isinstance(fresh, types.MethodType):
                raise TreeError(f"{g.name.rstrip('/')}/{name}: this version has no such method")
            return _Link(str(g.attrs[how]), fresh.__func__)
        return _scalar(g.attrs[how], str(g.attrs.get(f"type:{name}", "float")))

    def group(self, node, fresh):
        kind = str(node.attrs.get(KIND, ""))
        path = node.name
        if kind == "object":
            cname = str(node.attrs.get(CLASS, ""))
            cls = self.allowed.get(cname)
            if cls is None:
                raise TreeError(f"{path} names class {cname!r}, which is not part of a "
                                "sphpipe solver: refused, nothing was run")
            obj = fresh if type(fresh) is cls else cls.__new__(cls)
            self.placed[path] = obj
            stored = self.names(node)
            if obj is fresh:
                missing = [k for k, v in fields(fresh).items()
                           if k not in stored and not is_model(v)]
                if missing:
                    raise TreeError(f"{path} has no {missing[0]!r} (written by a version "
                                    "without it)")
                old = fields(fresh)
            else:
                old = {}
            for k, how in stored.items():
                v = self.value(node, k, how, old.get(k))
                self._set(obj, k, v, setter=lambda o, key, val: object.__setattr__(o, key, val))
            return obj
        if kind in ("list", "tuple"):
            n = int(node.attrs[LENGTH])
            stored = self.names(node)
            seq = fresh if isinstance(fresh, list) and kind == "list" else []
            items = []
            for i in range(n):
                if str(i) not in stored:
                    raise TreeError(f"{path} lacks item {i}")
                f = fresh[i] if isinstance(fresh, (list, tuple)) and i < len(fresh) else None
                items.append(self.value(node, str(i), stored[str(i)], f))
            if kind == "tuple":
                if any(isinstance(v, _Link) for v in items):
                    return _Pending(path, items)  # made once the references are placed
                out = tuple(items)
            else:
                seq[:] = []
                out = seq
                for i, v in enumerate(items):
                    out.append(None)
                    self._set(out, i, v)
            self.placed[path] = out
            return out
        if kind == "dict":
            keys = json.loads(str(node.attrs[KEYS]))
            stored = self.names(node)
            out = fresh if isinstance(fresh, dict) else {}
            old = dict(out)
            out.clear()
            self.placed[path] = out
            for k in keys:
                if k not in stored:
                    raise TreeError(f"{path} lacks key {k!r}")
                out[k] = None
                self._set(out, k, self.value(node, k, stored[k], old.get(k)))
            return out
        raise TreeError(f"{path} is a group of unknown kind {kind!r}")

    def _set(self, target, key, value, setter=None):
        if isinstance(value, _Pending):
            self.pending.append((target, key, value, setter))
        elif isinstance(value, _Link):
            self.links.append((target, key, value, setter))
        elif setter is not None:
            setter(target, key, value)
        else:
            target[key] = value

    def link(self):
        for target, key, tup, setter in self.pending:
            items = []
            for v in tup.items:
                items.append(v.resolve(self.placed) if isinstance(v, _Link) else v)
            self.placed[tup.path] = value = tuple(items)
            if setter is not None:
                setter(target, key, value)
            else:
                target[key] = value
        for target, key, link, setter in self.links:
            value = link.resolve(self.placed)
            if setter is not None:
                setter(target, key, value)
            else:
                target[key] = value


class _Pending:
    """A tuple whose items include references, made in :meth:`_Reader.link`."""

    __slots__ = ("path", "items")

    def __init__(self, path, items):
        self.path, self.items = path, items


class _Link:
    """A reference to the value read at ``path`` (or, with ``func``, that function bound
    to it)."""

    __slots__ = ("path", "func")

    def __init__(self, path, func=None):
        self.path, self.func = path, func

    def resolve(self, placed):
        if self.path not in placed:
            raise TreeError(f"a reference to {self.path}, which the file does not hold")
        v = placed[self.path]
        if self.func is not None:
            if not _is_tree_object(v):
                raise TreeError(f"a method bound to {self.path}, which is no object")
            return types.MethodType(self.func, v)
        return v


def read_into(group, name, fresh, allowed):
    """The tree stored as member ``name`` of ``group``, read into ``fresh`` (an object of
    an allowed class, built the way the stored one was); ``allowed``: {module.qualname:
    class} of the classes the tree may hold. TreeError (one line) when the file names a
    class outside ``allowed``, lacks a name the fresh tree has, or stores an array of
    another dtype."""
    if name not in group:
        raise TreeError(f"no {group.name.rstrip('/')}/{name}")
    r = _Reader(allowed)
    out = r.group(group[name], fresh)
    if isinstance(out, _Pending):
        raise TreeError(f"{group[name].name}: a tuple of references at the root")
    r.link()
    return out
