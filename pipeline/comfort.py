"""The comfort functions of the contract's Python API, at their stable address.

``pipeline.comfort.weight`` and ``pipeline.comfort.sperling`` are promised to
notebook users; they live in :mod:`pipeline.analysis.comfort` with the rest
of the comfort indices. This module only re-exports them.
"""

from pipeline.analysis.comfort import nmv, sperling, weight, weighting_response

__all__ = ["nmv", "sperling", "weight", "weighting_response"]
