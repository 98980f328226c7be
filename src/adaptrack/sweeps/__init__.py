"""Parameter sweeps on Dask: the sweep schema, its runs, the results table and report.

Imports scenario and the layers below it; only cli imports it.
"""
