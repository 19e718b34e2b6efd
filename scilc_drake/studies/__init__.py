"""Studies: many runs on the Dask engine (sweep, reproduce, robustness), their
metrics, tables and figures (plots)."""
