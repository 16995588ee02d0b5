"""Transitional address of the two report stages ``pipeline/commands/process.py`` imports.

The reports live in :mod:`pipeline.outputs.run_report` (the run's page and its
stage) and :mod:`pipeline.outputs.campaign_report` (the campaign's page);
delete this module once ``process.py`` imports from there.
"""

from pipeline.outputs.campaign_report import write_campaign_report
from pipeline.outputs.run_report import write_report_stage

__all__ = ["write_campaign_report", "write_report_stage"]
