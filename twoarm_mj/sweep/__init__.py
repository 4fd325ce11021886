"""Sweeps: a base config, axes over any keys, points run in chunks on this machine's cores or on
a Dask cluster, results streamed to Parquet."""
