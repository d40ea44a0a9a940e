"""Batches and parameter sweeps on Dask distributed: many runs of the pipeline, their
simulations, surfaces and images as tasks on a local cluster, a running scheduler or a
Slurm / PBS cluster (dask-jobqueue). No click here (sphpipe/cli_batch.py is the command
line)."""

from .cluster import ClusterSpec, local_size, open_client
from .engine import BatchResult, run_batch
from .index import outcome, read_index, read_journal
from .points import (BatchError, Point, grid_points, parse_grid, read_sweep_file,
                     scene_points)

__all__ = ["BatchError", "BatchResult", "ClusterSpec", "Point", "grid_points", "local_size",
           "open_client", "outcome", "parse_grid", "read_index", "read_journal",
           "read_sweep_file", "run_batch", "scene_points"]
