"""Records at scale: generation, HDF5 storage and CSV files of recorded accelerations."""
