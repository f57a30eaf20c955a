"""The lab report: every assignment of the RLSS09 lab handout, run and written up at once.

``run_lab(out_dir)`` works through the 13 assignments in order and writes ``index.html`` (one
self-contained page), ``report.md``, ``results.json`` (every number shown) and the figures as
PNG files. ``mdpkit lab`` is its command line.
"""

from __future__ import annotations

from mdpkit.lab._core import LabSettings, Section
from mdpkit.lab.runner import SECTION_IDS, LabReport, run_lab

__all__ = ["SECTION_IDS", "LabReport", "LabSettings", "Section", "run_lab"]
