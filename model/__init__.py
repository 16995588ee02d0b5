"""railvib's model: physics and identification on arrays (never imports :mod:`pipeline`).

The generalized vehicle model of the seed paper (:mod:`model.vertical`,
:mod:`model.lateral` built by :mod:`model.assembly`), its frequency and time
responses, the run simulator, the isolation / absorber design rules, the one
Welch/CSD kernel (:mod:`model.spectral`) and the identification
(:mod:`model.identify`). See ``docs/model.md`` and ``docs/identification.md``.
"""
