"""The paper report of ``jifem paper``: markdown tables beside the paper's values, PNG figures,
``results.json``. The studies themselves are :mod:`jifem.studies.suite`'s."""

from jifem.report.figures import make_figures as make_figures
from jifem.report.markdown import render_markdown as render_markdown
from jifem.report.markdown import robustness_tables as robustness_tables
from jifem.report.markdown import studies_markdown as studies_markdown
from jifem.report.markdown import wing_tables as wing_tables
from jifem.report.writer import write_report as write_report
