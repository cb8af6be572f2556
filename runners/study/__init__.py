"""Studies: many closed-loop runs over parameters, seeds and scenarios, on Dask; gain tuning with Optuna."""
