"""railvib's pipeline: I/O, the streaming wide lane, the analyses, the fit stage, outputs, commands.

Sub-packages by concept, each importing only the layers below it (see
``docs/architecture.md``): :mod:`pipeline.io` (readers), :mod:`pipeline.dsp`
(signal processing), :mod:`pipeline.wide` (the streaming lane),
:mod:`pipeline.analysis`, :mod:`pipeline.fit`, :mod:`pipeline.outputs`,
:mod:`pipeline.commands`; the physics lives in the separate package :mod:`model`.
"""
