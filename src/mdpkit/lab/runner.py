"""``run_lab``: work through the handout's assignments in order and write the report."""

from __future__ import annotations

import contextlib
import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from mdpkit import __version__
from mdpkit._util import atomic_write_text, to_jsonable
from mdpkit._validate import integer
from mdpkit.errors import ValidationError
from mdpkit.lab import irl, learning, models, planning
from mdpkit.lab._core import Context, Image, LabSettings, Section, SectionSpec
from mdpkit.lab.render import to_html, to_markdown

__all__ = ["LabReport", "SECTION_IDS", "SPECS", "run_lab"]

#: Every assignment of the handout, in order.
SPECS: tuple[SectionSpec, ...] = models.SPECS + planning.SPECS + learning.SPECS + irl.SPECS
SECTION_IDS: tuple[str, ...] = tuple(spec.id for spec in SPECS)
TITLE = "mdpkit lab report: the RLSS09 reinforcement learning lab"

ProgressFactory = Callable[[float, str], contextlib.AbstractContextManager[Callable[[float], None]]]


@dataclass(frozen=True)
class LabReport:
    """What :func:`run_lab` wrote.

    Attributes
    ----------
    out_dir : Path
        The report folder.
    sections : tuple of Section
        In the handout's order.
    settings : LabSettings
        The experiment sizes used.
    seed : int
    quick : bool
    seconds : float
        Wall-clock time of the whole run.
    """

    out_dir: Path
    sections: tuple[Section, ...]
    settings: LabSettings
    seed: int
    quick: bool
    seconds: float

    @property
    def index_html(self) -> Path:
        return self.out_dir / "index.html"

    @property
    def report_md(self) -> Path:
        return self.out_dir / "report.md"

    @property
    def results_json(self) -> Path:
        return self.out_dir / "results.json"

    @property
    def figures(self) -> tuple[str, ...]:
        """Every figure file, relative to :attr:`out_dir`, in report order."""
        return tuple(f for s in self.sections for f in s.figures)

    def section(self, id: str) -> Section:
        """The section numbered ``id`` (e.g. ``"3.2"``)."""
        for s in self.sections:
            if s.id == id:
                return s
        raise ValidationError(f"no section {id!r} in this report")

    def results(self) -> dict[str, Any]:
        """The content of ``results.json``: every number the report shows."""
        return to_jsonable({
            "mdpkit_version": __version__,
            "seed": self.seed,
            "quick": self.quick,
            "settings": asdict(self.settings),
            "sections": {
                s.id: {"title": s.title, "figures": list(s.figures), "numbers": s.numbers,
                       "seconds": s.seconds}
                for s in self.sections
            },
            "seconds": self.seconds,
        })


def _check_args(
    out_dir: Any, seed: Any, only: Sequence[str] | None
) -> tuple[Path, int, tuple[SectionSpec, ...]]:
    integer(seed, "seed", minimum=0)
    try:
        out = Path(os.fspath(out_dir))
    except TypeError:
        raise ValidationError(f"out_dir must be a path, got {out_dir!r}") from None
    if out.exists() and not out.is_dir():
        raise ValidationError(f"output folder {str(out)!r} exists and is not a folder")
    if only is None:
        return out, seed, SPECS
    wanted = [str(i).strip() for i in only]
    unknown = [i for i in wanted if i not in SECTION_IDS]
    if unknown or not wanted:
        raise ValidationError(
            f"unknown assignment {unknown[0] if unknown else '(none given)'!r}; valid: "
            f"{', '.join(SECTION_IDS)}"
        )
    return out, seed, tuple(spec for spec in SPECS if spec.id in wanted)


def _ignore(n: float = 1) -> None:
    """The ``advance`` of a section run without a progress bar."""


def _figures(blocks: Sequence[Any]) -> tuple[str, ...]:
    return tuple(b.file for b in blocks if isinstance(b, Image))


def run_lab(
    out_dir: str | os.PathLike[str],
    *,
    quick: bool = False,
    seed: int = 0,
    only: Sequence[str] | None = None,
    on_section: Callable[[int, int, Section], None] | None = None,
    progress: ProgressFactory | None = None,
) -> LabReport:
    """Run the lab's assignments in order and write the report into ``out_dir``.

    Writes ``index.html`` (one self-contained page), ``report.md`` (the same content),
    ``results.json`` (every number shown; timings under keys ending in ``seconds``) and the
    figures as PNG files, each file atomically. The folder is created if needed.

    Parameters
    ----------
    out_dir : path
        The report folder; refused if it exists as a file.
    quick : bool
        Smaller experiments (fewer samples, episodes and task lengths); every section and
        every figure is still produced.
    seed : int
        Every random experiment draws from generators derived from it: the same seed gives
        the same ``results.json`` apart from timings.
    only : sequence of str, optional
        Run only these assignments (e.g. ``["1.1", "3.2"]``); default all 13.
    on_section : callable, optional
        ``on_section(done, total, section)`` after each finished section.
    progress : callable, optional
        ``progress(total, description)`` returning a context manager that yields
        ``advance(n)``, e.g. :func:`mdpkit._progress.progress`; one bar per section.

    Returns
    -------
    LabReport

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     report = run_lab(tmp, quick=True, only=["1.1"])
    ...     [s.id for s in report.sections], report.index_html.is_file()
    (['1.1'], True)
    """
    out, seed, specs = _check_args(out_dir, seed, only)
    out.mkdir(parents=True, exist_ok=True)
    settings = LabSettings.quick() if quick else LabSettings.default()
    ctx = Context(out_dir=out, settings=settings, seed=seed)
    start = time.perf_counter()
    sections = []
    for k, spec in enumerate(specs, start=1):
        begin = time.perf_counter()
        bar = (progress(spec.units(settings), f"[{k}/{len(specs)}] {spec.id} {spec.title}")
               if progress is not None else contextlib.nullcontext(_ignore))
        with bar as advance:
            ctx.advance = advance
            blocks, numbers = spec.build(ctx)
        section = Section(id=spec.id, title=spec.title, blocks=tuple(blocks),
                          figures=_figures(blocks), numbers=numbers,
                          seconds=time.perf_counter() - begin)
        sections.append(section)
        if on_section is not None:
            on_section(k, len(specs), section)
    report = LabReport(out_dir=out, sections=tuple(sections), settings=settings, seed=seed,
                       quick=quick, seconds=time.perf_counter() - start)
    _write(report)
    return report


def _write(report: LabReport) -> None:
    n = len(report.sections)
    meta = (f"mdpkit {__version__} · seed {report.seed} · "
            f"{'quick' if report.quick else 'default'} settings · {n} assignment"
            f"{'s' if n != 1 else ''} in {report.seconds:.1f} s · every number shown is also in "
            "`results.json`")
    files = {
        report.results_json: json.dumps(report.results(), indent=1, allow_nan=False) + "\n",
        report.report_md: to_markdown(report.sections, title=TITLE, meta=meta),
        report.index_html: to_html(report.sections, title=TITLE, meta=meta),
    }
    for path, text in files.items():
        atomic_write_text(path, text)
