"""What one run's stages hand to each other: the :class:`RunContext`.

Each stage of ``process`` (analysis, fit, report, recording) takes the
context and returns a new one with its results added; none edits it in
place. The report and the Rerun recording read everything from here.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline.config import Config
from pipeline.types import Run

if TYPE_CHECKING:  # types only: importing the stages here would load scipy before it is needed
    import pyarrow as pa

    from pipeline.analysis.stage import AnalysisResult
    from pipeline.wide.lane import WideResult


@dataclass(frozen=True)
class RunContext:
    """One run's results so far.

    Parameters
    ----------
    name : str
        Run name.
    cfg : Config
        The resolved config.
    config_path : str
        Where the config came from (for the report's provenance).
    wide : WideResult
        Wide-lane output: the analysis-lane run, raw-rate spectra, envelopes.
    analysis : AnalysisResult or None
        What the analysis stage found (events, spectra, couplings), once it ran.
    fit : dict or None
        The run's ``fit.json`` content once the identification stage ran.
    tables : dict of str to pyarrow.Table
        The contract's tables built so far, by name.
    out_dir : pathlib.Path
        Where the run's files are being written (a staging folder).
    stages : tuple of str
        Stages done, in order.
    """

    name: str
    cfg: Config
    config_path: str
    wide: WideResult
    out_dir: Path
    analysis: AnalysisResult | None = None
    fit: dict | None = None
    tables: dict[str, pa.Table] = field(default_factory=dict)
    stages: tuple[str, ...] = ()

    @property
    def run(self) -> Run:
        """The run at the analysis rate."""
        return self.wide.run

    def with_stage(self, stage: str, **changes: Any) -> RunContext:
        """A new context with ``changes`` and ``stage`` appended to the stages done."""
        return replace(self, stages=(*self.stages, stage), **changes)
