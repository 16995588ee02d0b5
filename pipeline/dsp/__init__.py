"""Signal processing on arrays and blocks: gaps, anti-alias decimation, Welch accumulation, band-pass.

The spectral estimator itself is :mod:`model.spectral` (one kernel for both
packages); :mod:`pipeline.dsp.welch` streams it block by block and turns its
errors into :class:`~pipeline.errors.InputError`. See ``docs/signal-processing.md``.
"""
