"""Building blocks of the lab report: content blocks, sections, settings and the run context.

A section's content is a tuple of blocks (:class:`Text`, :class:`Bullets`, :class:`Table`,
:class:`Pre`, :class:`Image`); :mod:`mdpkit.lab.render` turns the same blocks into Markdown
and HTML, so the two formats always agree.
"""

from __future__ import annotations

import gc
import os
import struct
import time
import zlib
from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mdpkit import worlds
from mdpkit.errors import ValidationError
from mdpkit.model import MDP
from mdpkit.planning import Solution, policy_iteration

__all__ = [
    "Bullets",
    "Context",
    "Image",
    "LabSettings",
    "Pre",
    "Section",
    "SectionSpec",
    "Table",
    "Text",
    "fmt",
    "labels",
    "time_calls",
    "TIMING_METHOD",
    "load_text",
    "machine_load",
]

#: Widest an image is drawn in the HTML page, in CSS pixels.
MAX_IMAGE_WIDTH = 880


@dataclass(frozen=True)
class Text:
    """A paragraph. Inline ``code`` in backticks and ``**bold**`` are the only markup."""

    text: str


@dataclass(frozen=True)
class Bullets:
    """A bulleted list of short paragraphs (same inline markup as :class:`Text`)."""

    items: tuple[str, ...]


@dataclass(frozen=True)
class Table:
    """A table of already formatted cells; ``align`` holds ``"l"`` or ``"r"`` per column."""

    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    caption: str = ""
    align: tuple[str, ...] = ()


@dataclass(frozen=True)
class Pre:
    """Preformatted text (policies and values drawn with characters), with an optional title."""

    text: str
    title: str = ""


@dataclass(frozen=True)
class Image:
    """A PNG written into the report folder: file name, alternative text, caption, pixel size."""

    file: str
    alt: str
    caption: str
    width: int
    height: int

    @property
    def display_size(self) -> tuple[int, int]:
        """``(width, height)`` in CSS pixels: the PNG's size, shrunk to fit the page."""
        scale = min(1.0, MAX_IMAGE_WIDTH / self.width)
        return max(1, round(self.width * scale)), max(1, round(self.height * scale))


Block = Text | Bullets | Table | Pre | Image


@dataclass(frozen=True)
class Section:
    """One assignment of the handout, as the report shows it.

    Attributes
    ----------
    id : str
        The handout's number, e.g. ``"1.1"``.
    title : str
    blocks : tuple of blocks
        The content, in order.
    figures : tuple of str
        File names of the PNG figures (relative to the report folder).
    numbers : dict
        Every number the section shows, for ``results.json``; timings sit under keys ending
        in ``seconds`` and the machine load measured with them under ``load``; everything
        else is determined by the seed.
    seconds : float
        Wall-clock time spent on the section.
    """

    id: str
    title: str
    blocks: tuple[Block, ...]
    figures: tuple[str, ...]
    numbers: dict[str, Any]
    seconds: float

    @property
    def anchor(self) -> str:
        """The HTML anchor of the section, e.g. ``"s1-1"``."""
        return "s" + self.id.replace(".", "-")


@dataclass(frozen=True)
class LabSettings:
    """Sizes of the experiments; :meth:`default` and :meth:`quick` are the two presets.

    Attributes
    ----------
    learn_steps : int
        Samples per learning run (assignments 3.1, 3.2, 3.4).
    lambda_steps : int
        Samples per TD(λ) run (assignment 3.3, one run per λ, world, policy and seed).
    lambdas : tuple of float
        The trace decays of TD(λ) (assignment 3.3).
    lambda_seeds : int
        Independent TD(λ) runs per λ, world and policy (the error bars of 3.3).
    scaling_goals : int
        Longest task of the scaling study (assignment 1.3 f).
    scaling_repeats : int
        Random goal sequences per task length.
    pomdp_episodes : int
        Episodes per POMDP rule (assignment 1.4).
    pomdp_horizon : int
        Steps per POMDP episode.
    pomdp_horizons : tuple of int
        Shorter horizons at which the success rates of 1.4 are also measured.
    pomdp_rtol : float
        Target relative gap of the point-based POMDP solver.
    demos_per_state : int
        Demonstrated pairs per state for ML IRL (assignment 4.2).
    eta : float
        Confidence of the softmax demonstrator.
    demo_sweep : tuple of int
        Demonstrations per state of the 4.2 sweep (policy errors against demonstrations).
    demo_seeds : int
        Seeds per point of the 4.2 sweep.
    timing_repeats : int
        Interleaved timing rounds (:func:`time_calls`); the report shows the median.
    """

    learn_steps: int
    lambda_steps: int
    lambdas: tuple[float, ...]
    lambda_seeds: int
    scaling_goals: int
    scaling_repeats: int
    pomdp_episodes: int
    pomdp_horizon: int
    pomdp_horizons: tuple[int, ...]
    pomdp_rtol: float
    demos_per_state: int
    eta: float
    demo_sweep: tuple[int, ...]
    demo_seeds: int
    timing_repeats: int

    @classmethod
    def default(cls) -> LabSettings:
        """The full report (about a minute on a quiet two-core machine)."""
        return cls(
            learn_steps=8_000_000,
            lambda_steps=1_000_000,
            lambdas=(0.0, 0.5, 0.8, 0.9, 1.0),
            lambda_seeds=5,
            scaling_goals=60,
            scaling_repeats=3,
            pomdp_episodes=1000,
            pomdp_horizon=50,
            pomdp_horizons=(6, 8, 12, 20),
            pomdp_rtol=3e-3,
            demos_per_state=200,
            eta=10.0,
            demo_sweep=(20, 200, 1000, 5000, 50_000),
            demo_seeds=20,
            timing_repeats=21,
        )

    @classmethod
    def quick(cls) -> LabSettings:
        """Smaller experiments for tests and a first look (every section and figure)."""
        return cls(
            learn_steps=400_000,
            lambda_steps=200_000,
            lambdas=(0.0, 0.5, 0.9, 1.0),
            lambda_seeds=3,
            scaling_goals=8,
            scaling_repeats=2,
            pomdp_episodes=300,
            pomdp_horizon=50,
            pomdp_horizons=(6, 8, 12, 20),
            pomdp_rtol=2e-2,
            demos_per_state=200,
            eta=10.0,
            demo_sweep=(200, 5000, 50_000),
            demo_seeds=5,
            timing_repeats=11,
        )


def png_size(data: bytes) -> tuple[int, int]:
    """``(width, height)`` from a PNG's IHDR chunk."""
    if data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
        raise ValueError("not a PNG file")
    width, height = struct.unpack(">II", data[16:24])
    return int(width), int(height)


@dataclass
class Context:
    """What a section builder gets: the output folder, the settings, seeds, shared solutions.

    Attributes
    ----------
    out_dir : Path
        The report folder; figures are written there.
    settings : LabSettings
    seed : int
        The run's seed; :meth:`rng` derives every generator from it.
    advance : callable
        ``advance(n)`` moves the section's progress bar by ``n`` units.
    cache : dict
        Results shared between sections (e.g. the planner timings of 2.2 and 2.3), so that
        one measurement is shown everywhere it appears.
    """

    out_dir: Path
    settings: LabSettings
    seed: int
    advance: Callable[[float], None] = field(default=lambda n: None)
    _worlds: dict[str, MDP] = field(default_factory=dict)
    _optimal: dict[str, Solution] = field(default_factory=dict)
    cache: dict[str, Any] = field(default_factory=dict)

    def rng(self, *key: Any) -> np.random.Generator:
        """A generator for ``key`` (e.g. ``("3.2", "stochastic", 1)``), derived from the seed."""
        words = [zlib.crc32(str(k).encode("utf-8")) for k in key]
        return np.random.default_rng(np.random.SeedSequence([self.seed, *words]))

    def world(self, name: str) -> MDP:
        """The lab world ``name`` (built once per run)."""
        if name not in self._worlds:
            self._worlds[name] = worlds.lab(name)
        return self._worlds[name]

    def optimal(self, name: str) -> Solution:
        """Policy iteration on the lab world ``name`` (solved once per run), the exact answer."""
        if name not in self._optimal:
            self._optimal[name] = policy_iteration(self.world(name))
        return self._optimal[name]

    def save(self, fig: Any, file: str, alt: str, caption: str) -> Image:
        """Write ``fig`` as ``out_dir/file`` (PNG, atomically) and return its :class:`Image`."""
        from mdpkit import plot

        path = plot.save(fig, self.out_dir / file)
        width, height = png_size(path.read_bytes()[:24])
        return Image(file=file, alt=alt, caption=caption, width=width, height=height)


#: How :func:`time_calls` measures, in words the report prints beside every timing.
TIMING_METHOD = (
    "Timing: every call is run once to warm up; then {repeats} rounds, in each of which the "
    "{n} calls of this table run in a freshly shuffled order, each repeated enough times "
    "(at least once) to last about 5 ms, with Python's garbage collector off; the figure is "
    "the median over the rounds of the time per call (wall clock, `time.perf_counter`)."
)


def machine_load() -> dict[str, float]:
    """The one-minute load average and the CPU count, to print beside timings (0 if unknown)."""
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        load = 0.0
    return {"load_average": float(load), "cpus": float(os.cpu_count() or 1)}


def load_text(load: Mapping[str, float], between: str = "worlds") -> str:
    """``"Load average 3.1 on 2 CPUs during the measurement."`` and what it implies.

    ``between`` names what the timed rows are (``"worlds"``, ``"tasks"``).
    """
    per_cpu = load["load_average"] / load["cpus"]
    text = (
        f" Load average {load['load_average']:.1f} on {load['cpus']:g} CPUs when the "
        "measurement started"
    )
    if per_cpu > 1.0:
        return text + (
            ": the machine was busy with other work, so these times are noisy and "
            f"may differ between {between} by more than the work does."
        )
    return text + "."


#: Least wall-clock time of one timed batch of calls (see :func:`time_calls`).
TIMING_BATCH = 5e-3


def time_calls(
    calls: Mapping[Hashable, Callable[[], Any]], repeats: int, rng: np.random.Generator
) -> tuple[dict[Hashable, Any], dict[Hashable, float]]:
    """The one timing rule of the report: warm-up, interleaved shuffled rounds, median.

    Each call is first run once (warm-up, which also measures it); in every round it is run
    ``k`` times in a row, ``k`` chosen so that the batch lasts about :data:`TIMING_BATCH`,
    with the garbage collector disabled as :mod:`timeit` does. The time per call is the
    median over the rounds of the batch time divided by ``k``.

    Parameters
    ----------
    calls : mapping of key to a callable without arguments
        What to time; every call of one table goes in one mapping so that all share the
        same conditions.
    repeats : int
        Rounds; each runs every call once, in an order drawn from ``rng``.
    rng : numpy.random.Generator
        Draws the order of each round.

    Returns
    -------
    results : dict
        The return value of each call's last run.
    seconds : dict
        The median wall-clock seconds of each call over the rounds.

    Examples
    --------
    >>> import numpy as np
    >>> out, sec = time_calls({"a": lambda: 1, "b": lambda: 2}, 3, np.random.default_rng(0))
    >>> out, sorted(sec)
    ({'a': 1, 'b': 2}, ['a', 'b'])
    """
    keys = list(calls)
    results: dict[Hashable, Any] = {}
    batch: dict[Hashable, int] = {}
    for k in keys:
        start = time.perf_counter()
        results[k] = calls[k]()
        once = time.perf_counter() - start
        batch[k] = max(1, int(np.ceil(TIMING_BATCH / max(once, 1e-9))))
    times: dict[Hashable, list[float]] = {k: [] for k in keys}
    enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(max(1, int(repeats))):
            for i in rng.permutation(len(keys)):
                k = keys[int(i)]
                f, n = calls[k], batch[k]
                start = time.perf_counter()
                for _ in range(n):
                    results[k] = f()
                times[k].append((time.perf_counter() - start) / n)
    finally:
        if enabled:
            gc.enable()
    return results, {k: float(np.median(v)) for k, v in times.items()}


def _one_unit(settings: LabSettings) -> int:
    return 1


@dataclass(frozen=True)
class SectionSpec:
    """How to build one section: its id and title, the builder, and its progress units."""

    id: str
    title: str
    build: Callable[[Context], tuple[Sequence[Block], dict[str, Any]]]
    units: Callable[[LabSettings], int] = _one_unit


def fmt(x: float, digits: int = 4) -> str:
    """A number for a table cell: ``digits`` significant digits, plain notation when short."""
    v = float(x)
    if v == 0:
        return "0"
    return f"{v:.{digits}g}"


def labels(mdp: MDP, states: Iterable[Any]) -> str:
    """Lab labels (1-based) of ``states`` (0-based indices), comma separated, or ``none``."""
    out = [mdp.state_labels[int(x)] for x in states]
    return ", ".join(out) if out else "none"


def cell_state(mdp: MDP, char: str) -> int:
    """The state index of the first grid cell holding ``char`` (``"G"`` goal, ``"~"`` puddle)."""
    geo = mdp.geometry
    cells = geo.cells_of(char) if geo is not None else []
    found = geo.state_at(*cells[0]) if geo is not None and cells else None
    if found is None:
        raise ValidationError(f"the model has no grid cell {char!r}")
    return found
