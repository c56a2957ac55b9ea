"""Input and output: HDF5 results (crash-safe), later checkpoints."""
