"""Reading runs: one sub-package per file format, all behind the same :class:`~pipeline.io.base.Block` stream.

:func:`pipeline.io.registry.open_run` picks the reader from the suffix table
:data:`~pipeline.io.registry.READERS`. A reader's job ends at SI samples with
times; the grid and quality policy is the wide lane's, shared by every format.
Writers of the same formats (for the simulator and the tests) sit beside the readers.
"""
