"""A study's summary table (``summary.csv``, ``summary.md``) and figures, from its stored rows."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs_alliance.study.figures import plot_study
from gcs_alliance.study.spec import Study
from gcs_alliance.study.stats import markdown_table, summarize
from gcs_alliance.study.store import RowStore


@dataclass(frozen=True)
class StudyReport:
    rows: list[dict[str, Any]]  # this study's stored rows (other studies' keys left out)
    lines: list[dict[str, Any]]  # one per cell
    by: list[str]
    markdown: str
    figures: list[Path]


def study_rows(study: Study, out_dir: Path) -> list[dict[str, Any]]:
    """The stored rows of ``study``, in grid order, one per trial key."""
    table = RowStore(out_dir).read()
    if table is None:
        return []
    by_key = {r["key"]: r for r in table.to_pylist()}
    return [by_key[t.key] for t in study.trials if t.key in by_key]


def write_report(study: Study, out_dir: Path, *, figures: bool = True) -> StudyReport:
    rows = study_rows(study, out_dir)
    by = list(study.axes) or ["seed"]
    lines = summarize(rows, by) if rows else []
    md = markdown_table(lines, by) if lines else ""
    if lines:
        with (out_dir / "summary.csv").open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(lines[0]))
            writer.writeheader()
            writer.writerows(lines)
        (out_dir / "summary.md").write_text(md)
    axes = study.axes or {"seed": tuple(sorted({t.seed for t in study.trials}))}
    paths = plot_study(rows, axes, out_dir, study.name) if figures and rows else []
    return StudyReport(rows, lines, by, md, paths)
