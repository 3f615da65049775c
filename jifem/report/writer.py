"""Write the paper report: ``report.md``, ``studies.md``, ``results.json`` and the figures."""

from __future__ import annotations

import json
import pathlib

from jifem.io.jsonable import to_jsonable
from jifem.report.figures import make_figures
from jifem.report.markdown import render_markdown, studies_markdown
from jifem.studies.suite import PaperStudies, paper_results

__all__ = ["write_report"]


def write_report(studies: PaperStudies, out_dir, figures: bool = True) -> pathlib.Path:
    """Write ``report.md``, ``studies.md`` (the docs/studies.md tables), ``results.json``
    (:func:`jifem.studies.suite.paper_results`, with the figures' names in "meta") and the
    figures into ``out_dir``; returns the path of report.md."""
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files, note = make_figures(studies, out) if figures else ([], "figures: off")
    results = paper_results(studies)
    results["meta"] = {**results["meta"], "figures": [pathlib.Path(f).name for f in files]}
    (out / "results.json").write_text(json.dumps(to_jsonable(results), indent=1) + "\n")
    path = out / "report.md"
    path.write_text(render_markdown(results, files, note))
    (out / "studies.md").write_text(studies_markdown(results))
    return path
