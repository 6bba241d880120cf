"""The sweep engine: points, processes or Dask, cache, results. It knows a model only through its adapter."""
