"""Numba threads for a process that shares the machine with others."""


def limit_numba_threads(threads):
    """Run this process's Numba kernels on ``threads`` threads (at least 1, at most the
    NUMBA_NUM_THREADS it was started with); None leaves them as they are."""
    if threads:
        import numba

        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
