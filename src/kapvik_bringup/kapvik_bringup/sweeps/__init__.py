"""Sweeps: many `kapvik sim` runs over combinations of parameters, as Dask tasks.

dimensions: one run's parameters and the table of what a spec may sweep; spec: the spec
format and its expansion into runs; engine: the runs on Dask; store: the results folder;
report: summary.md and max_error.png.
"""
