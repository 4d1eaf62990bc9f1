"""Evaluation at scale: ``pronghorn sweep``, a scenario over seeds and parameters as Ray tasks.

``plan`` (what runs, checked first), ``task`` (one run in a worker, as ``pronghorn run`` runs it),
``engine`` (Ray, timeouts, the journal), ``table`` (Parquet and CSV), ``report`` (``summary.md``
with Wilson intervals, plots) and ``command`` (the command line).
"""

from pronghorn.sweep.plan import Run, SweepError, SweepPlan

__all__ = ["Run", "SweepError", "SweepPlan"]
