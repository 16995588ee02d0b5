"""The fit stage: identified suspensions and car-body modes, model vs measurement, ``fit.json``.

The estimators and fits are :mod:`model.identify`; this package chooses the
channels, bands and resolutions and writes the results. See ``docs/identification.md``.
"""
