"""The analysis lane on whole arrays: hunting, spectra and peaks, coupling, comfort.

:func:`pipeline.analysis.stage.analyse_run` runs them and returns an
:class:`~pipeline.analysis.stage.AnalysisResult` with the contract's tables.
See ``docs/hunting.md``, ``docs/comfort.md`` and ``docs/signal-processing.md``.
"""
