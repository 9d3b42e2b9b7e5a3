"""The run layer: batches of cases, their execution (local processes or Dask), sweeps and their ensemble file."""
