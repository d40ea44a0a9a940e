"""The words of a batch's progress line (engine.run_batch passes them as its progress
callback's ``info``): the run furthest on and the stage it is in, then how many runs are
running, done, waiting and failed, e.g.

    run 3/4 (melting_point=345): simulating, 20/61 frames written; 2 running, 1 done, 1 waiting

A run's units, which engine._Run.ticks counts as they are done (or found up to date):
its simulation, a surface and an image per frame, and the movie, in that order.
"""

STAGES = ("simulate", "reconstruct", "render", "movie")
_WORDS = {"simulate": ("simulating", "frames written"),
          "reconstruct": ("reconstructing", "surfaces done"),
          "render": ("rendering", "images done")}


def units(frames):
    """A run's units in all: a simulation, a surface and an image per frame, a movie."""
    return 2 + 2 * frames


def stage_progress(run):
    """(done, total) of the stage ``run`` is in; None where that is not known (a
    simulation before its worker's first news, the movie). ``run``: engine._Run (its
    stage, ticks, frames, sim_frames, plan)."""
    if run.stage == "simulate":
        if run.ticks:  # done (the unit is counted as the task comes back)
            return run.frames, run.frames
        return None if run.sim_frames is None else (run.sim_frames, run.frames)
    if run.stage == "reconstruct":
        return run.ticks - 1, run.frames
    if run.stage == "render":
        pngs = getattr(run.plan, "pngs", None)  # a frame without surface has no image
        return run.ticks - 1 - run.frames, run.frames if pngs is None else len(pngs)
    return None


def _active(run):
    """Settled (done, failed) or not, whether the run has begun: a unit of it done, or
    its simulation running (a simulation task the cluster has not started yet waits)."""
    return run.stage not in ("done", "failed") and (run.ticks > 0 or run.sim_frames is not None)


def _lead(run):
    """How far on ``run`` is: its stage, then the share of that stage done."""
    p = stage_progress(run)
    return STAGES.index(run.stage), (p[0] / p[1] if p and p[1] else 0.0)


def describe(runs):
    """The progress line's words for ``runs`` (engine._Run, in point order)."""
    active = [(k, r) for k, r in enumerate(runs, 1) if _active(r)]
    done = sum(r.stage == "done" for r in runs)
    failed = sum(r.stage == "failed" for r in runs)
    counts = ((len(active), "running"), (done, "done"),
              (len(runs) - len(active) - done - failed, "waiting"), (failed, "failed"))
    totals = ", ".join(f"{n} {what}" for n, what in counts if n)
    if not active:
        return totals
    k, lead = max(active, key=lambda e: _lead(e[1]))  # the first of the furthest on
    if lead.stage == "movie":
        words = "making the movie"
    else:
        verb, what = _WORDS[lead.stage]
        p = stage_progress(lead)
        words = verb if p is None else f"{verb}, {p[0]}/{p[1]} {what}"
    return f"run {k}/{len(runs)} ({lead.point.name}): {words}; {totals}"
