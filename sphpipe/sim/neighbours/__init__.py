"""Neighbours of the simulation: the cell sort of the state (sort.py, on the grid of
sphpipe/grid.py that the surface walks too) and the pair list built on it (pair_list.py)."""
