"""Neighbours: the uniform grid, its one traversal and the cell sort, and the pair list
built on it."""
