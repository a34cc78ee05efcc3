"""Experiments: one closed-loop trial and its outcome, runs of trials and sweeps on Dask, logs and exports, and the
back-ends of `batbot plan` and `batbot estimate`."""
