"""Reports: tables, figures and decision panels of a campaign or a sweep (paper V-D, VI, Fig. 3-5)."""

from mdarqn_cli.report.build import report, report_campaign, report_sweep

__all__ = ["report", "report_campaign", "report_sweep"]
