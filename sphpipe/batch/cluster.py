"""Where a batch's tasks run: a Dask cluster (Dask distributed; dask-jobqueue for Slurm
and PBS), started here or reached at its scheduler's address.

Each Dask worker runs one task at a time (one Dask thread); inside it, a simulation or a
reconstruction uses ``threads`` Numba threads. On a local cluster workers x threads never
exceeds the cores: oversubscribed OpenMP threads ran single tests 20-60x slower here.
"""

import contextlib
import dataclasses
import logging
import os

from .points import BatchError

CLUSTERS = ("local", "slurm", "pbs")


@dataclasses.dataclass(frozen=True)
class ClusterSpec:
    """How to get a cluster.

    scheduler : address of a running scheduler (``tcp://HOST:PORT``), or None to start one.
    kind : ``local`` (a LocalCluster of worker processes on this machine), ``slurm`` or
        ``pbs`` (jobs through dask-jobqueue, one worker per job).
    workers : Dask workers (local) or jobs (slurm, pbs); None: as many as the cores allow.
    threads : Numba threads per task; None: the cores shared out among the local workers,
        or what the workers were started with (NUMBA_NUM_THREADS) on a running cluster.
    queue, account, walltime, memory : the jobs' resources (slurm, pbs).
    """

    scheduler: str | None = None
    kind: str = "local"
    workers: int | None = None
    threads: int | None = None
    queue: str | None = None
    account: str | None = None
    walltime: str = "01:00:00"
    memory: str = "8GB"


def local_size(workers, threads, points, cores=None):
    """(workers, threads) of a local cluster for a batch of ``points`` runs: by default
    one worker per point up to the cores, the cores shared out among them; refused when
    workers x threads would exceed the cores."""
    cores = cores or os.cpu_count() or 1
    if workers is None:
        workers = max(1, min(cores // (threads or 1), max(points, 1)))
    if threads is None:
        threads = max(1, cores // workers)
    if workers * threads > cores:
        raise BatchError(f"--workers {workers} x --threads {threads} = {workers * threads} "
                         f"threads on {cores} cores: oversubscribed threads run 20-60x slower "
                         "(docs/batch.md); lower one of them")
    return workers, threads


def jobqueue_cluster(spec, threads):
    """A dask-jobqueue cluster for ``spec.kind`` (not yet scaled): each job books
    ``threads`` cores and runs one Dask worker of one thread, whose tasks use ``threads``
    Numba threads."""
    try:
        import dask_jobqueue
    except ImportError:
        raise BatchError(f"--cluster {spec.kind}: needs dask-jobqueue "
                         "(pip install dask-jobqueue)") from None
    common = dict(cores=1, processes=1, memory=spec.memory, walltime=spec.walltime,
                  queue=spec.queue, account=spec.account,
                  job_script_prologue=[f"export NUMBA_NUM_THREADS={threads}",
                                       "export OMP_NUM_THREADS=1",
                                       f"export LP_NUM_THREADS={threads}"])
    if spec.kind == "slurm":
        return dask_jobqueue.SLURMCluster(job_cpu=threads, **common)
    if spec.kind == "pbs":
        return dask_jobqueue.PBSCluster(
            resource_spec=f"select=1:ncpus={threads}:mem={spec.memory}", **common)
    raise BatchError(f"--cluster {spec.kind}: expected one of {', '.join(CLUSTERS)}")


def _local_cluster(LocalCluster, workers, threads, quiet):
    """Worker processes on loopback with one Dask thread and ``threads`` Numba threads
    each (and as many Mesa llvmpipe threads for the images). Dask's nanny sets MALLOC_TRIM_THRESHOLD_ in its workers' environment, which
    turns off glibc's adaptive mmap threshold: every large array is then mapped and
    unmapped anew, and a frame's surface took 0.41 s instead of 0.33 s (measured, 40k
    particles); we leave glibc its default."""
    import dask

    environ = {k: v for k, v in dask.config.get("distributed.nanny.pre-spawn-environ").items()
               if k != "MALLOC_TRIM_THRESHOLD_"}
    with dask.config.set({"distributed.nanny.pre-spawn-environ": environ}):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            host="127.0.0.1", dashboard_address=":0", silence_logs=quiet,
                            env={"NUMBA_NUM_THREADS": str(threads), "OMP_NUM_THREADS": "1",
                                 "LP_NUM_THREADS": str(threads)})


class _CancelRace(logging.Filter):
    """Drops tornado's report of a known race on Ctrl-C: distributed's ``sync`` schedules
    ``cancel`` on the event loop as the interrupt propagates, and when the loop is closed
    first (our client and cluster shut down on the way out) tornado logs the callback's
    exception with a traceback, on stderr, after the one line the interrupt gets (seen
    once in a full `make test`, tests/test_batch_cli.py's Ctrl-C test)."""

    def filter(self, record):
        return "sync.<locals>.cancel" not in record.getMessage()


def _quiet_cancel_race():
    log = logging.getLogger("tornado.application")
    if not any(isinstance(f, _CancelRace) for f in log.filters):
        log.addFilter(_CancelRace())


@contextlib.contextmanager
def open_client(spec, points=1, announce=None):
    """A connected ``distributed.Client`` for ``spec`` and the Numba threads per task
    (None: leave the workers' own); the cluster it started is closed on exit.
    ``announce(line)`` is told the dashboard's address."""
    from distributed import Client, LocalCluster

    _quiet_cancel_race()
    quiet = logging.ERROR  # a lost worker is logged as a warning; the batch says what failed
    if spec.scheduler:
        if spec.kind != "local":
            raise BatchError(f"--scheduler and --cluster {spec.kind}: give one of them")
        try:
            client = Client(spec.scheduler, timeout="30s")
        except (OSError, ValueError) as e:  # TimeoutError is an OSError
            raise BatchError(f"--scheduler {spec.scheduler}: cannot connect "
                             f"({' '.join(str(e).split()) or type(e).__name__})") from None
        threads = spec.threads
        cluster = None
    elif spec.kind == "local":
        workers, threads = local_size(spec.workers, spec.threads, points)
        cluster = _local_cluster(LocalCluster, workers, threads, quiet)
        client = Client(cluster)
    else:
        threads = spec.threads or 1
        cluster = jobqueue_cluster(spec, threads)
        cluster.scale(jobs=spec.workers or 1)
        client = Client(cluster)
    try:
        if announce:
            announce(f"Dask dashboard: {client.dashboard_link}")
        yield client, threads
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
