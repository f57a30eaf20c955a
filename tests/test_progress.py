"""Progress reports away from a terminal (src/mdpkit/_progress.py)."""

from __future__ import annotations

import mdpkit._progress as progress_module
from mdpkit._progress import _duration, _lines, progress


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_a_long_run_reports_progress_and_the_time_left(capsys):
    clock = Clock()
    advance = _lines(1_000_000, "RTDP on stochastic", clock)
    clock.now += 3.0  # compilation before the first units: not counted
    advance(1_000)
    clock.now += 1.0
    advance(2_000)
    clock.now += 3.9
    advance(1)
    assert capsys.readouterr().err == ""  # quiet for QUIET_SECONDS after the first units
    clock.now += 0.1
    advance(1_999)  # 5,000 done, 4,000 of them in the 5 s since the first: 800 per second
    err = capsys.readouterr().err
    left = _duration((1_000_000 - 5_000) / 800)
    assert err == f"RTDP on stochastic: 5,000 of 1,000,000 (0.5 %) in 8 s, about {left} left\n"
    assert left == "21 min"
    clock.now += 7.0
    advance(1)
    assert capsys.readouterr().err == ""  # the next report waits until the elapsed time doubles
    clock.now += 1.0
    advance(1)
    assert "in 16 s" in capsys.readouterr().err
    clock.now += 100.0
    advance(1_000_000)
    assert capsys.readouterr().err == ""  # done: nothing more to say


def test_durations():
    assert [_duration(s) for s in (3, 119, 600, 9000, 3e5)] == [
        "3 s",
        "119 s",
        "10 min",
        "2.5 h",
        "3.5 days",
    ]


def test_disabled_progress_is_silent(monkeypatch, capsys):
    monkeypatch.setattr(progress_module, "QUIET_SECONDS", 0.0)
    with progress(10, "quiet", enabled=False) as advance:
        advance(5)
    with progress(10, "loud") as advance:  # not a terminal here: lines
        advance(5)
    assert capsys.readouterr().err.startswith("loud: 5 of 10 (50.0 %)")
