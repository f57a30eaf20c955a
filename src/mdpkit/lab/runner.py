"""``run_lab``: work through the handout's assignments in order and write the report."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from mdpkit import __version__
from mdpkit._util import _HOST, _umask, atomic_write_text, remove_dead_leftovers, to_jsonable
from mdpkit._validate import integer
from mdpkit.errors import ValidationError
from mdpkit.lab import irl, learning, models, planning
from mdpkit.lab._core import Context, Image, LabSettings, Section, SectionSpec
from mdpkit.lab.render import to_html, to_markdown

fcntl: Any
try:
    import fcntl
except ImportError:  # pragma: no cover (Windows)
    fcntl = None

__all__ = ["LabReport", "SECTION_IDS", "SPECS", "run_lab"]

#: Every assignment of the handout, in order.
SPECS: tuple[SectionSpec, ...] = models.SPECS + planning.SPECS + learning.SPECS + irl.SPECS
SECTION_IDS: tuple[str, ...] = tuple(spec.id for spec in SPECS)
#: The files every report holds besides its figures.
REPORT_FILES = ("index.html", "report.md", "results.json")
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
        """The HTML report, ``out_dir / "index.html"``."""
        return self.out_dir / "index.html"

    @property
    def report_md(self) -> Path:
        """The Markdown report, ``out_dir / "report.md"``."""
        return self.out_dir / "report.md"

    @property
    def results_json(self) -> Path:
        """The machine-readable results, ``out_dir / "results.json"``."""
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
        out: dict[str, Any] = to_jsonable(
            {
                "mdpkit_version": __version__,
                "seed": self.seed,
                "quick": self.quick,
                "settings": asdict(self.settings),
                "sections": {
                    s.id: {
                        "title": s.title,
                        "figures": list(s.figures),
                        "numbers": s.numbers,
                        "seconds": s.seconds,
                    }
                    for s in self.sections
                },
                "seconds": self.seconds,
            }
        )
        return out


def _check_args(
    out_dir: Any, seed: Any, only: Sequence[str] | None
) -> tuple[Path, int, tuple[SectionSpec, ...]]:
    integer(seed, "seed", minimum=0)
    try:
        text = os.fspath(out_dir)
    except TypeError:
        raise ValidationError(f"out_dir must be a path, got {out_dir!r}") from None
    if not isinstance(text, str) or not text.strip():
        raise ValidationError(f"out_dir must name a folder, got {text!r}")
    out = Path(text)
    if out.exists() and not out.is_dir():
        raise ValidationError(f"output folder {str(out)!r} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not any((out / f).is_file() for f in REPORT_FILES):
        raise ValidationError(
            f"output folder {str(out)!r} is not empty and holds no mdpkit report "
            f"({', '.join(REPORT_FILES)}); it would be replaced: give a new or empty folder"
        )
    if out.resolve() == Path(out.resolve().anchor):
        raise ValidationError(f"output folder {str(out)!r} is a file-system root")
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
    figures as PNG files. The report is all-or-nothing: it is built in a temporary sibling
    folder and swapped in at the end, so ``out_dir`` holds either the earlier report or the
    new one, never a mix; an error, Ctrl-C or any fatal signal Python can catch removes the
    temporary folder and leaves ``out_dir`` untouched. A run holds a lock on ``out_dir``
    (the file ``.NAME.lock`` beside it, released by the system when the run ends, however it
    ends): a second run on the same folder is refused while the first writes. Temporary
    folders of runs that were killed outright (SIGKILL) are removed by the next run; they
    are recognised by the host and process id in their names, the process being gone.

    Parameters
    ----------
    out_dir : path
        The report folder, replaced as a whole. Refused if it is empty text (``""``), a file,
        or a non-empty folder holding no report (no ``index.html``, ``report.md`` or
        ``results.json``). Its parent folders are created if needed.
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

    Raises
    ------
    ValidationError
        For a bad ``out_dir``, ``seed`` or ``only``, or an ``out_dir`` that another run is
        writing.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     report = run_lab(tmp, quick=True, only=["1.1"])
    ...     [s.id for s in report.sections], report.index_html.is_file()
    (['1.1'], True)
    """
    out, seed, specs = _check_args(out_dir, seed, only)
    settings = LabSettings.quick() if quick else LabSettings.default()
    out.parent.mkdir(parents=True, exist_ok=True)
    with _staging(out) as build:
        ctx = Context(out_dir=build, settings=settings, seed=seed)
        start = time.perf_counter()
        sections = []
        for k, spec in enumerate(specs, start=1):
            begin = time.perf_counter()
            bar = (
                progress(spec.units(settings), f"[{k}/{len(specs)}] {spec.id} {spec.title}")
                if progress is not None
                else contextlib.nullcontext(_ignore)
            )
            with bar as advance:
                ctx.advance = advance
                blocks, numbers = spec.build(ctx)
            section = Section(
                id=spec.id,
                title=spec.title,
                blocks=tuple(blocks),
                figures=_figures(blocks),
                numbers=numbers,
                seconds=time.perf_counter() - begin,
            )
            sections.append(section)
            if on_section is not None:
                on_section(k, len(specs), section)
        report = LabReport(
            out_dir=build,
            sections=tuple(sections),
            settings=settings,
            seed=seed,
            quick=quick,
            seconds=time.perf_counter() - start,
        )
        _write(report)
    return dataclasses.replace(report, out_dir=out)


#: Signals whose default action ends the process. While a report is built, each one left at
#: its default action first removes the staging folder, then ends the process as the signal
#: asked; SIGINT (Python's KeyboardInterrupt) removes it and raises KeyboardInterrupt.
_FATAL_SIGNALS = tuple(
    getattr(signal, name)
    for name in (
        "SIGTERM",
        "SIGHUP",
        "SIGQUIT",
        "SIGUSR1",
        "SIGUSR2",
        "SIGALRM",
        "SIGXCPU",
        "SIGXFSZ",
        "SIGVTALRM",
        "SIGPROF",
    )
    if hasattr(signal, name)
)


@contextlib.contextmanager
def _handlers(handler: Callable[[int, Any], None]) -> Iterator[None]:
    """Install ``handler`` for SIGINT and each fatal signal still at its default action."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {}
    for sig in _FATAL_SIGNALS:
        if signal.getsignal(sig) == signal.SIG_DFL:
            saved[sig] = signal.signal(sig, handler)
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        saved[signal.SIGINT] = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        for sig, old in saved.items():
            signal.signal(sig, old)


def _owned(out: Path) -> str:
    """Prefix of this process's temporary siblings of ``out`` (read by remove_dead_leftovers)."""
    return f".{out.name}.{_HOST}.{os.getpid()}."


@contextlib.contextmanager
def _report_lock(out: Path) -> Iterator[Path | None]:
    """Hold the lock file ``.NAME.lock`` beside ``out`` while a run writes ``out``.

    An advisory ``flock``: the system releases it when its process ends, even by SIGKILL, so
    a lock is never stale. A second run on the same folder is refused at once, naming the
    host and process that hold it. Where ``fcntl`` is missing (Windows) no lock is taken.
    """
    if fcntl is None:
        yield None
        return
    path = out.parent / f".{out.name}.lock"
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666 & ~_umask())
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").split()
            os.close(fd)
            who = f" (host {holder[0]}, pid {holder[1]})" if len(holder) == 2 else ""
            raise ValidationError(
                f"another mdpkit lab run{who} is writing {str(out)!r}: wait for it to end, or "
                "write the report to another folder"
            ) from None
        try:  # the run that held the lock may have removed the file before this one locked it
            same = os.path.samestat(os.fstat(fd), os.stat(path))
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{_HOST} {os.getpid()}\n".encode(), 0)
        yield path
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)
        os.close(fd)


@contextlib.contextmanager
def _staging(out: Path) -> Iterator[Path]:
    """:func:`_building` with the report's lock held (:func:`_report_lock`)."""
    with _report_lock(out) as lock, _building(out, lock) as build:
        yield build


@contextlib.contextmanager
def _building(out: Path, lock: Path | None) -> Iterator[Path]:
    """Build the report in a temporary sibling of ``out``; swap it in if the block succeeds.

    Whatever stops the block (an error, Ctrl-C, a fatal signal) removes the sibling and
    leaves ``out`` as it was; a fatal signal then ends the process as it would have. The
    cleanup runs inside the signal handler itself, so it happens even when the signal lands
    where Python cannot raise (a weak-reference callback, a destructor). The swap (``out`` to
    a second sibling, the new folder to ``out``, the old one removed) runs with the signals
    blocked, so ``out`` holds the old report or the new one.
    """
    for suffix in (".building", ".old"):  # left by runs killed before they could clean up
        remove_dead_leftovers(out.parent, out.name, suffix)
    with _signals_blocked():
        build = Path(tempfile.mkdtemp(prefix=_owned(out), suffix=".building", dir=out.parent))
    interrupted = []

    def on_signal(signum: int, frame: Any) -> None:
        with _signals_blocked():
            shutil.rmtree(build, ignore_errors=True)
            if lock is not None and signum != signal.SIGINT:  # the process ends here
                with contextlib.suppress(OSError):
                    os.unlink(lock)
        if signum == signal.SIGINT:
            interrupted.append(signum)
            raise KeyboardInterrupt
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)

    default_hook = sys.unraisablehook

    def quiet_interrupts(unraisable: Any) -> None:
        # A KeyboardInterrupt raised by on_signal inside a callback Python cannot unwind (a
        # weak-reference callback, a destructor) is reported as "Exception ignored"; the
        # interrupt is already recorded and re-raised when the block ends, so drop the report.
        if not (interrupted and isinstance(unraisable.exc_value, KeyboardInterrupt)):
            default_hook(unraisable)

    sys.unraisablehook = quiet_interrupts
    with _handlers(on_signal), _restore_hook(default_hook):
        try:
            yield build
            if interrupted:
                raise KeyboardInterrupt
            _swap(build, out)
        except BaseException:
            if interrupted:
                raise KeyboardInterrupt from None
            raise
        finally:
            with _signals_blocked():
                shutil.rmtree(build, ignore_errors=True)


@contextlib.contextmanager
def _restore_hook(hook: Any) -> Iterator[None]:
    """Put ``sys.unraisablehook`` back to ``hook`` when the block ends."""
    try:
        yield
    finally:
        sys.unraisablehook = hook


@contextlib.contextmanager
def _signals_blocked() -> Iterator[None]:
    """Defer SIGINT and the fatal signals until the block ends (main thread only)."""
    if not hasattr(signal, "pthread_sigmask") or (
        threading.current_thread() is not threading.main_thread()
    ):
        yield
        return
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, *_FATAL_SIGNALS})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


def _swap(build: Path, out: Path) -> None:
    """Move the finished ``build`` folder to ``out``, replacing an older report."""
    with _signals_blocked():
        os.chmod(build, 0o777 & ~_umask())
        old = None
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=_owned(out), suffix=".old", dir=out.parent))
            os.replace(out, old / out.name)
        try:
            os.replace(build, out)
        except OSError:
            if old is not None:
                os.replace(old / out.name, out)
            raise
        finally:
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)


def _write(report: LabReport) -> None:
    n = len(report.sections)
    meta = (
        f"mdpkit {__version__} · seed {report.seed} · "
        f"{'quick' if report.quick else 'default'} settings · {n} assignment"
        f"{'s' if n != 1 else ''} in {report.seconds:.1f} s · every number shown is also in "
        "`results.json`"
    )
    files = {
        report.results_json: json.dumps(report.results(), indent=1, allow_nan=False) + "\n",
        report.report_md: to_markdown(report.sections, title=TITLE, meta=meta),
        report.index_html: to_html(report.sections, title=TITLE, meta=meta),
    }
    for path, text in files.items():
        atomic_write_text(path, text)
