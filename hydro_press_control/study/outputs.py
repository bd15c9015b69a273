"""The outputs of a finished study: ``runs.parquet``, ``summary.json``, ``report.md`` and the rest.

:func:`write_outputs` merges the Parquet parts, summarizes them (:mod:`.summary`) and writes the
report (:mod:`.report`).  It needs pyarrow, not Dask.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from hydro_press_control.study import table
from hydro_press_control.study.report import write_report
from hydro_press_control.study.spec import StudySpec
from hydro_press_control.study.summary import summarize


def write_outputs(
    spec: StudySpec, out_dir: str | Path, engine: dict[str, Any] | None = None, figures: bool = True
) -> dict[str, Any]:
    """Write every output of a study whose runs are all in ``out_dir/parts``; returns the summary.

    Raises
    ------
    FileNotFoundError
        If there are no parts.
    """
    out = Path(out_dir)
    merged = table.merge_parts(out)
    columns = table.columns(merged)
    summary = summarize(
        columns,
        spec.governors,
        [p.name for p in spec.profiles],
        spec.parameter_keys,
        [u.key for u in spec.grid_axes],
    )
    summary = {
        "study": spec.name,
        "source": spec.source,
        "seed": spec.seed,
        "samples": spec.samples,
        "grid_points": spec.grid_size,
        "params": spec.params_file,
        "parameters": list(spec.parameter_keys),
        **summary,
    }
    written = write_report(spec, columns, summary, out, figures=figures)
    summary["worst"] = written["worst"]
    summary["figures"] = written["figures"]
    if engine is not None:
        summary["engine"] = engine
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return summary
