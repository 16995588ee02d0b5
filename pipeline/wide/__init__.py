"""The streaming wide lane: blocks on their grid, quality, raw-rate spectra, envelopes, decimation.

:func:`pipeline.wide.lane.read_run` reads a run once, block by block, and
returns the analysis-lane :class:`~pipeline.types.Run` with the quality table,
raw-rate spectra and envelopes. See ``docs/signal-processing.md``.
"""
