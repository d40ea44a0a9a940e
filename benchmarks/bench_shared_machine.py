"""A simulation beside another CPU-bound process (issue 31).

Runs a fixed short scene (the dam break at --scale 0.5, 4,563 particles, the first
--duration seconds) through `sphpipe simulate` on the shipped defaults: alone, beside a
busy loop (`python -c "while True: pass"`), and beside an identical `sphpipe simulate`
(both timed); prints steps per second (the run's steps over its frames' wall
seconds, as the frame file records them: start-up excluded) for each, medians of
--repeats, and each shared case's ratio to alone. Each repetition also prints the CPU
that processes not of the benchmark took meanwhile (the machine is shared: a figure
taken beside someone else's job is not "alone").

    .venv/bin/python benchmarks/bench_shared_machine.py [--repeats 3] [--duration 0.2]
        [--fixed]   # also the former default: a fixed thread count (SPHPIPE_ADAPT_THREADS=0)

The first run fills the Numba cache (NUMBA_CACHE_DIR, default .numba_cache) and is not
timed. --fixed beside a busy process took minutes per repetition on 2 cores (about 3
steps/s): give it a short --duration.
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SCENE = ROOT / "scenes" / "dam_break.toml"
SPHPIPE = [sys.executable, "-m", "sphpipe.cli", "simulate"]


def command(out, scale, duration):
    return SPHPIPE + [str(SCENE), "-o", str(out), "--scale", str(scale),
                      "--set", f"simulation.duration={duration}", "--no-progress"]


def steps_per_s(proc, h5):
    """The run's steps over its frames' wall seconds (frame attributes ``steps_in_frame``
    and ``wall_seconds``, frame 0, the initial state, left out)."""
    import h5py

    _, err = proc.communicate()
    if proc.returncode:
        raise SystemExit(f"simulate failed ({proc.returncode}): {err.strip()[-400:]}")
    with h5py.File(h5, "r") as f:
        frames = [f["frames"][k].attrs for k in sorted(f["frames"])[1:]]
        return (sum(int(a["steps_in_frame"]) for a in frames)
                / sum(float(a["wall_seconds"]) for a in frames))


class Foreign:
    """The CPU that processes not of this benchmark took during a case, in cores: the
    CPUs' busy time (/proc/stat) less this process's and its finished children's (the
    timed simulates) and ``hog_seconds`` (the busy loop's, still running then)."""

    def __init__(self):
        from sphpipe.threads import _proc_stat_busy, usable_cpus

        self._busy = lambda: _proc_stat_busy(usable_cpus())
        self.t, self.b, self.o = time.monotonic(), self._busy(), self._ours()

    @staticmethod
    def _ours():
        t = os.times()
        return t.user + t.system + t.children_user + t.children_system

    def cores(self, hog_seconds=0.0):
        dt = time.monotonic() - self.t
        return max(0.0, (self._busy() - self.b - (self._ours() - self.o) - hog_seconds) / dt)


def one(case, env, tmp, scale, duration):
    """(steps/s of the timed simulate(s) in ``case``: alone, busy or sim; the cores
    other processes, the busy loop not counted, took meanwhile)."""
    start = lambda name: subprocess.Popen(command(Path(tmp) / name, scale, duration),
                                          env=env, stdout=subprocess.PIPE,
                                          stderr=subprocess.PIPE, text=True)
    foreign = Foreign()
    if case == "alone":
        return [steps_per_s(start("a.h5"), Path(tmp) / "a.h5")], foreign.cores()
    if case == "busy":
        hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        try:
            time.sleep(0.5)
            rate = steps_per_s(start("a.h5"), Path(tmp) / "a.h5")
            return [rate], foreign.cores(_cpu_seconds(hog.pid))
        finally:
            hog.kill()
            hog.wait()
    a, b = start("a.h5"), start("b.h5")
    rates = [steps_per_s(a, Path(tmp) / "a.h5"), steps_per_s(b, Path(tmp) / "b.h5")]
    return rates, foreign.cores()


def _cpu_seconds(pid):
    """CPU seconds of a running child (/proc/PID/stat utime + stime)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scale", type=float, default=0.5)
    ap.add_argument("--duration", type=float, default=0.2)
    ap.add_argument("--fixed", action="store_true",
                    help="also time the former default (SPHPIPE_ADAPT_THREADS=0)")
    ap.add_argument("--cases", default="alone,busy,sim")
    args = ap.parse_args()
    base = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    base.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))
    modes = {"shipped defaults": base}
    if args.fixed:
        modes["fixed threads (before)"] = dict(base, SPHPIPE_ADAPT_THREADS="0")
    cases = args.cases.split(",")
    with tempfile.TemporaryDirectory(prefix="sphpipe-shared-") as tmp:
        subprocess.run(command(Path(tmp) / "warm.h5", args.scale, 0.05), env=base, check=True,
                       capture_output=True)  # fills the Numba cache
        results = {}
        for r in range(args.repeats):
            for mode, env in modes.items():
                for case in cases:
                    rates, foreign = one(case, env, tmp, args.scale, args.duration)
                    results.setdefault((mode, case), []).extend(rates)
                    print(f"  repeat {r + 1} {mode:24s} {case:6s} "
                          f"{', '.join(f'{x:.1f}' for x in rates)} steps/s "
                          f"(processes not of this benchmark took {foreign:.2f} CPUs)",
                          flush=True)
    print(f"\ndam break --scale {args.scale}, {args.duration} s, {os.cpu_count()} CPUs, "
          f"medians of {args.repeats} (steps/s; beside a simulate: both runs' figures):")
    for mode in modes:
        alone = statistics.median(results[(mode, "alone")]) if "alone" in cases else None
        for case in cases:
            m = statistics.median(results[(mode, case)])
            ratio = f"  {alone / m:5.1f}x slower than alone" if alone and case != "alone" else ""
            label = {"alone": "alone", "busy": "beside a busy loop",
                     "sim": "beside an identical simulate"}[case]
            print(f"  {mode:24s} {label:30s} {m:8.1f}{ratio}")


if __name__ == "__main__":
    main()
