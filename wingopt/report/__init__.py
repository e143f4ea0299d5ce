"""The study report (``wingopt report``): tables beside the paper's values, figures,
differences from the paper and provenance, built only from locked artifacts."""

from wingopt.report.render import REPORT_DIR, build, write_report
from wingopt.report.study import ReportError, Study

__all__ = ["REPORT_DIR", "ReportError", "Study", "build", "write_report"]
