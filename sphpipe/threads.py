"""Numba threads for a process that shares the machine with others.

Why (issue 31). Numba's parallel kernels here run on its OpenMP layer (libgomp; this
project's Numba has no TBB), whose idle threads spin, by default for about 300,000
iterations (a few ms), before they sleep. A solver step runs dozens of parallel
regions a fraction of a millisecond apart, so the pool threads never sleep: every
thread is always runnable. When another CPU-bound process takes a core, the step's
threads outnumber the free cores, and every region waits at its end for a thread the
kernel has descheduled for a time slice. Measured on the project's 2-core machine
(dam break at scale 0.5, 4,563 particles; docs/performance.md#beside-another-process
gives the commands): 2 threads alone 180-230 steps/s; beside an identical simulation,
or another job that took one CPU, 2.7 steps/s (70x slower, not 2x); one thread beside
such a process 77-128. Letting the threads sleep instead
(OMP_WAIT_POLICY=PASSIVE or GOMP_SPINCOUNT=0) rescues the shared case but makes a run
alone 15-20% slower (176-182 steps/s: every region then waits for its threads to wake),
and Numba's workqueue layer is slower still alone (117). So the threads keep spinning
and the process runs no more threads than there are free CPUs: a ThreadGovernor measures,
every half second of a run, how much CPU time other processes took on the CPUs this
process may use (/proc/stat less this process's own time) and sets the Numba thread
count to the CPUs left (at least 1, at most the count the process started with).
Frames do not depend on the thread count (tests/test_resume.py, docs/physics.md), so a
run whose count changes writes the same frames bit for bit.
"""

import math
import os
import time

# Other processes may take this much of a core before a thread is given up: the
# system's own noise here is 0.0-0.05 of a core; another simulation, or a thread that
# competes with ours, 0.65-1.0.
SLACK = 0.25
# Seconds between two looks at the machine during a run.
EVERY = 0.5
# SPHPIPE_ADAPT_THREADS=0 keeps the thread count fixed (a benchmark of a thread count).
OFF_VALUES = ("0", "no", "off", "false")


def limit_numba_threads(threads):
    """Run this process's Numba kernels on ``threads`` threads (at least 1, at most the
    NUMBA_NUM_THREADS it was started with); None leaves them as they are."""
    if threads:
        import numba

        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))


def usable_cpus():
    """The CPUs this process may run on (its affinity; all of them where the system
    does not say)."""
    try:
        return sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return list(range(os.cpu_count() or 1))


def choose_threads(limit, cpus, others):
    """The Numba threads to run with: ``cpus`` CPUs of which other processes take
    ``others`` (in cores, e.g. 1.0 for one busy process), no more than ``limit``. A
    thread is given up for each core (or part above SLACK) the others take, so that no
    thread of ours waits for a core; never fewer than 1."""
    busy = math.ceil(others - SLACK) if others > SLACK else 0
    return max(1, min(int(limit), int(cpus) - busy))


def _proc_stat_busy(cpus):
    """Seconds the CPUs ``cpus`` have been busy since boot (/proc/stat: all but idle and
    iowait), or None where there is no /proc/stat."""
    want = {f"cpu{c}" for c in cpus}
    tick = os.sysconf("SC_CLK_TCK")
    total = 0
    try:
        with open("/proc/stat") as f:
            for line in f:
                parts = line.split()
                if parts and parts[0] in want:
                    v = [int(x) for x in parts[1:9]]
                    total += sum(v) - v[3] - v[4]
    except (OSError, ValueError):
        return None
    return total / tick


def _own_cpu():
    t = os.times()
    return t.user + t.system


class CpuMeter:
    """The CPU other processes take on ``cpus``, in cores, between two readings: the
    CPUs' busy time (/proc/stat) less this process's own (every thread's). Where there
    is no /proc/stat, the one-minute load average less this process's own use stands in."""

    def __init__(self, cpus=None, busy=None, own=None, clock=time.monotonic, loadavg=None):
        self.cpus = list(cpus if cpus is not None else usable_cpus())
        self._busy = busy or (lambda: _proc_stat_busy(self.cpus))
        self._own = own or _own_cpu
        self._clock = clock
        self._loadavg = loadavg or (lambda: os.getloadavg()[0])
        self.reset()

    def reset(self):
        self.t, self.b, self.o = self._clock(), self._busy(), self._own()

    def elapsed(self):
        return self._clock() - self.t

    def others(self):
        """Cores other processes took since the last reading (or creation); the reading
        starts anew."""
        t, b, o = self._clock(), self._busy(), self._own()
        dt = t - self.t
        if dt <= 0:
            return 0.0
        if b is None or self.b is None:
            try:
                load = self._loadavg()
            except OSError:
                load = 0.0
            value = load - (o - self.o) / dt
        else:
            value = ((b - self.b) - (o - self.o)) / dt
        self.t, self.b, self.o = t, b, o
        return max(0.0, value)


class ThreadGovernor:
    """Keeps a run's Numba threads at the CPUs other processes leave free (see the
    module's docstring). Make it as early as possible (its first look covers the time
    from then to the first step), then call ``poll()`` often, between two steps: it
    looks at the machine every ``every`` seconds and sets ``numba.set_num_threads``.
    ``note(line)`` is told once, the first time the count goes down. Disabled (poll
    does nothing) with SPHPIPE_ADAPT_THREADS=0 or when the process has one thread."""

    def __init__(self, note=None, every=EVERY, meter=None, limit=None, set_threads=None,
                 environ=None):
        environ = os.environ if environ is None else environ
        self.meter = meter or CpuMeter()
        self.every = every
        self.note = note
        self._set = set_threads
        if limit is None:
            import numba

            limit = numba.get_num_threads()
        self.limit = self.threads = int(limit)
        self.cpus = len(self.meter.cpus)
        self.enabled = (environ.get("SPHPIPE_ADAPT_THREADS", "1").strip().lower()
                        not in OFF_VALUES and self.limit > 1)
        self.noted = False
        self.last_others = 0.0

    def poll(self):
        """Look at the machine if ``every`` seconds have passed since the last look;
        returns the thread count now."""
        if not self.enabled or self.meter.elapsed() < self.every:
            return self.threads
        self.last_others = others = self.meter.others()
        n = choose_threads(self.limit, self.cpus, others)
        if n != self.threads:
            self._apply(n)
            if n < self.limit and not self.noted and self.note is not None:
                self.noted = True
                self.note(self.describe())
        return self.threads

    def describe(self):
        """E.g. '1.0 of 2 CPUs busy with other processes: 1 Numba thread (of 2)'."""
        return (f"{self.last_others:.1f} of {self.cpus} CPUs busy with other processes: "
                f"{self.threads} Numba thread{'s' if self.threads != 1 else ''} "
                f"(of {self.limit})")

    def _apply(self, n):
        if self._set is not None:
            self._set(n)
        else:
            import numba

            numba.set_num_threads(n)
        self.threads = n

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.restore()

    def restore(self):
        """Back to the thread count the process had before (what runs next, e.g. `run`'s
        surfaces, starts from it again)."""
        if self.threads != self.limit:
            self._apply(self.limit)

    def wrap_stop(self, stop=None):
        """``stop`` (sim.run.simulate's, asked after every step) that also polls."""
        def stop_and_poll():
            self.poll()
            return stop() if stop is not None else None
        return stop_and_poll
