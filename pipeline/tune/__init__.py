"""``railvib tune``: the equipment mount that would make the car body ride best.

:mod:`pipeline.tune.cases` loads processed runs (``fit.json`` and
``frame_csd.npz``) into the identified model and its parameter scenarios,
:mod:`pipeline.tune.search` searches the mount frequency and damping within
the limits, :mod:`pipeline.tune.result` writes ``tune.json``. The physics is
:mod:`model.tune`; the method and its limits: ``docs/design-rules.md`` §8.
"""
