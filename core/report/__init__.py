"""The training report (SPEC §5 ``GET /v1/jobs/{id}/report``): one self-contained HTML page.

:func:`render_report` turns a job result into the plots of the papers: the recordings
aligned at the event (S Figs. 2, 5), the channel subsets (S Fig. 3), the window sizes
(S Fig. 4), the SVM grids, S Tables I–II, K Table I, and one validation recording replayed
through the learned detector and the threshold baseline (S IV). Modules: ``_render`` (the
page), ``_html`` (escaping, tables), ``_search_figures``, ``_svm_figures``, ``_replay``,
``_tables``, ``_common``.
"""

from ._common import figure_png
from ._render import render_report
from .job import job_report

__all__ = ["figure_png", "job_report", "render_report"]
