"""A batch's index (``sweep.json`` / ``batch.json``): a record per point, for a study to
read, and each run's outcome summary read off its frame file; and the batch's journal
(``batch.log``): a JSON line per output a task produced.
"""

import json
import os
import socket
import time

import numpy as np

from ..io.atomic import write_text
from ..io.frames import frame_names, open_frames
from ..phases import Phase


def outcome(h5):
    """What a study compares between runs, read off the frame file ``h5``: frames,
    particles (in the scene at the end), simulated time, ``bodies`` (connected solid
    bodies in the last frame), ``solid_share`` (share of those particles that are solid,
    elastic or rigid), ``max_speed`` (m/s, the largest particle speed in any frame; walls
    and fixed fluid left out) and ``complete``."""
    with open_frames(h5) as f:
        names = frame_names(f)
        top = 0.0
        for n in names:
            g = f["frames"][n]
            moving = ~np.isin(g["phase"][()], (Phase.BOUNDARY, Phase.WAITING))
            v = g["velocity"][()][moving]
            if len(v):
                top = max(top, float(np.sqrt((v.astype(np.float64) ** 2).sum(axis=1)).max()))
        last = f["frames"][names[-1]]
        phase = last["phase"][()]
        present = phase != Phase.WAITING
        body = last["body_id"][()][present]
        solid = np.isin(phase[present], (Phase.ELASTIC, Phase.RIGID))
        return {"frames": len(names), "particles": int(present.sum()),
                "time": float(last.attrs["time"]),
                "bodies": int(len(np.unique(body[body >= 0]))),
                "solid_share": round(float(solid.mean()) if len(solid) else 0.0, 6),
                "max_speed": round(top, 6),
                "complete": bool(f.attrs.get("complete", False))}


def read_index(path):
    """The points of an index file by name ({} when there is none or it is unreadable)."""
    try:
        with open(path) as fh:
            return {p["name"]: p for p in json.load(fh).get("points", [])}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}


def write_index(path, doc):
    """Write the index atomically; an unchanged one is not touched."""
    write_text(path, json.dumps(doc, indent=1, sort_keys=False) + "\n")


def journal(log, output, task, started):
    """Append to the batch's journal ``log`` that ``task`` produced ``output`` (one JSON
    line: one write of fewer than PIPE_BUF bytes to a file opened for appending, so lines
    of workers writing at once do not interleave)."""
    if not log:
        return
    line = json.dumps({"output": os.path.relpath(output, os.path.dirname(log)), "task": task,
                       "host": socket.gethostname(), "pid": os.getpid(),
                       "seconds": round(time.time() - started, 3),
                       "finished": time.strftime("%Y-%m-%dT%H:%M:%S")}) + "\n"
    fd = os.open(log, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line.encode())
    finally:
        os.close(fd)


def journal_missing(log, output, task, started):
    """``journal`` for a task that found its ``output`` made already: a retry of a task
    whose worker died after writing the output and before journaling it (seen once in a
    fresh-clone test run). The line is written when the journal does not name the output
    yet, so that the journal still lists every output exactly once."""
    if not log:
        return
    name = os.path.relpath(output, os.path.dirname(log))
    if all(r.get("output") != name for r in read_journal(log)):
        journal(log, output, task, started)


def read_journal(log):
    """The journal's records, in order ([] when there is none). A line that is not a
    JSON record (cut short by a full disk, or damaged) is left out: the journal only
    records outputs, and journal_missing then names that output again rather than fail
    the task that asked."""
    try:
        with open(log, encoding="utf-8", errors="replace") as fh:
            lines = [line for line in fh if line.strip()]
    except OSError:
        return []
    records = []
    for line in lines:
        try:
            rec = json.loads(line)
        except ValueError:
            continue
        if isinstance(rec, dict):
            records.append(rec)
    return records
