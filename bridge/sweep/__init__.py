"""``survnet sweep``: planning the grid, the local pool, Dask, the report, statistics, figures, CLI."""
