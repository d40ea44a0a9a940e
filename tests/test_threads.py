"""The Numba thread governor (issue 31, sphpipe/threads.py): a run takes no more threads
than the CPUs other processes leave it, and says so once. The mechanism only: the speed
it buys is measured by benchmarks/bench_shared_machine.py, not here."""

import os

import pytest

from sphpipe import threads
from sphpipe.threads import CpuMeter, ThreadGovernor, choose_threads
from tiny_scene import TINY
from cli_helpers import cli_here


@pytest.mark.parametrize("limit, cpus, others, want", [
    (2, 2, 0.0, 2),     # alone
    (2, 2, 0.05, 2),    # the system's own noise
    (2, 2, 0.25, 2),    # up to SLACK of a core is tolerated
    (2, 2, 0.3, 1),     # a process that takes part of a core costs a thread
    (2, 2, 0.65, 1),    # a busy loop beside two of our spinning threads reads so
    (2, 2, 1.0, 1),     # one busy process
    (2, 2, 2.0, 1),     # never fewer than one
    (1, 2, 0.0, 1),     # never more than the limit
    (16, 16, 3.1, 13),
    (4, 16, 10.0, 4),   # the limit, not the free CPUs, bounds
    (4, 16, 13.0, 3),
    (8, 4, 0.0, 4),     # no more than the CPUs this process may use
])
def test_thread_choice_for_a_given_load(limit, cpus, others, want):
    assert choose_threads(limit, cpus, others) == want


def test_usable_cpus_are_the_affinity():
    if hasattr(os, "sched_getaffinity"):
        assert threads.usable_cpus() == sorted(os.sched_getaffinity(0))
    assert len(threads.usable_cpus()) >= 1


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_meter_counts_other_processes_not_its_own():
    clock, busy, own = Clock(), [10.0], [3.0]
    meter = CpuMeter(cpus=[0, 1], busy=lambda: busy[0], own=lambda: own[0], clock=clock)
    clock.t, busy[0], own[0] = 2.0, 14.0, 5.0   # 4 CPU-s busy, 2 of them ours, in 2 s
    assert meter.others() == pytest.approx(1.0)
    clock.t, busy[0], own[0] = 3.0, 15.8, 6.8   # the reading starts anew: all ours
    assert meter.others() == pytest.approx(0.0)


def test_meter_without_proc_stat_takes_the_load_average():
    clock, own = Clock(), [0.0]
    meter = CpuMeter(cpus=[0, 1], busy=lambda: None, own=lambda: own[0], clock=clock,
                     loadavg=lambda: 2.0)
    clock.t, own[0] = 1.0, 1.0   # we used one core of the load of 2
    assert meter.others() == pytest.approx(1.0)


def test_meter_reads_this_machine():
    meter = CpuMeter()
    assert meter.others() >= 0.0


class FakeMeter:
    """others() as scripted; elapsed() as the test sets it."""

    def __init__(self, readings, cpus=2):
        self.readings, self.cpus, self.since = list(readings), list(range(cpus)), 0.0

    def elapsed(self):
        return self.since

    def others(self):
        self.since = 0.0
        return self.readings.pop(0)


def governor(readings, limit=2, environ=None):
    meter, applied, notes = FakeMeter(readings), [], []
    g = ThreadGovernor(note=notes.append, meter=meter, limit=limit,
                       set_threads=applied.append, environ=environ or {})
    return g, meter, applied, notes


def test_governor_follows_the_load_and_says_so_once():
    g, meter, applied, notes = governor([1.0, 1.0, 0.0, 0.9])
    assert g.poll() == 2 and applied == []          # too soon to look
    meter.since = 0.6
    assert g.poll() == 1 and applied == [1]         # a busy process: one thread
    assert notes == ["1.0 of 2 CPUs busy with other processes: 1 Numba thread (of 2)"]
    meter.since = 0.6
    assert g.poll() == 1 and applied == [1]         # still busy: nothing to change
    meter.since = 0.6
    assert g.poll() == 2 and applied == [1, 2]      # gone: both threads again
    meter.since = 0.6
    assert g.poll() == 1 and applied == [1, 2, 1]
    assert len(notes) == 1                          # said once
    with g:
        pass
    assert applied == [1, 2, 1, 2]                  # the process's count given back


def test_wrapped_stop_polls_and_passes_the_signal_on():
    g, meter, applied, _ = governor([1.0])
    meter.since = 0.6
    assert g.wrap_stop(lambda: 15)() == 15
    assert applied == [1]
    assert g.wrap_stop()() is None


@pytest.mark.parametrize("environ, limit", [({"SPHPIPE_ADAPT_THREADS": "0"}, 2),
                                            ({"SPHPIPE_ADAPT_THREADS": "off"}, 2),
                                            ({}, 1)])
def test_governor_off(environ, limit):
    """SPHPIPE_ADAPT_THREADS=0 keeps the count; a process of one thread has none to give."""
    g, meter, applied, notes = governor([1.0], limit=limit, environ=environ)
    meter.since = 10.0
    assert g.poll() == limit and applied == [] and notes == []


def test_simulate_gives_up_a_thread_beside_a_busy_process(tmp_path, capsys, monkeypatch):
    """`sphpipe simulate` polls the governor between steps: with another process taking
    a CPU it runs on one thread, says so once, and gives the count back at the end."""
    import numba

    applied = []
    monkeypatch.setattr(numba, "get_num_threads", lambda: 2)
    monkeypatch.setattr(numba, "set_num_threads", applied.append)  # counted, not changed
    monkeypatch.setattr(CpuMeter, "elapsed", lambda self: 1.0)
    monkeypatch.setattr(CpuMeter, "others", lambda self: 1.0)
    monkeypatch.setattr(threads, "usable_cpus", lambda: [0, 1])
    monkeypatch.delenv("SPHPIPE_ADAPT_THREADS", raising=False)
    (tmp_path / "tiny.toml").write_text(TINY)
    r = cli_here(["simulate", "tiny.toml", "-o", "tiny.h5", "--progress"], capsys,
                 monkeypatch, tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stderr.count("1.0 of 2 CPUs busy with other processes: 1 Numba thread "
                          "(of 2)") == 1
    assert applied == [1, 2]
