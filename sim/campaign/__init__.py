"""Monte Carlo campaigns: the campaign file and its expansion (spec), one run on a worker (worker), the
campaign folder (store), executors (local pool, Dask), the driver, and the policy comparison (compare)."""
