"""File formats: HDF5 frame files (write, read) and exports."""
