"""The shared count type and model loading of the subcommands (src/mdpkit/commands/_common.py)."""

from __future__ import annotations

import argparse

import pytest

from mdpkit.cli import build_parser, main
from mdpkit.commands._common import MAX_COUNT, count


@pytest.mark.parametrize(
    ("text", "n"),
    [
        ("1", 1),
        ("2000000", 2_000_000),
        ("2_000_000", 2_000_000),
        ("2e6", 2_000_000),
        ("2E6", 2_000_000),
        ("1.5e3", 1500),
        (" 7 ", 7),
        ("1e9", 10**9),
    ],
)
def test_count_accepts_whole_numbers(text, n):
    assert count()(text) == n


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("1e30", "is 1e30, expected at most 1_000_000_000"),
        ("9" * 5000, "expected at most"),
        ("0", "is 0, expected at least 1"),
        ("-3", "is -3, expected at least 1"),
        ("1.5", "'1.5': expected a whole number"),
        ("1.5e0", "is 1.5e0, expected a whole number"),
        ("²", "'²': expected a whole number"),
        ("٣", "'٣': expected a whole number"),
        ("nan", "'nan': expected a whole number"),
        ("inf", "'inf': expected a whole number"),
        ("", "'': expected a whole number"),
        ("1__0", "'1__0': expected a whole number"),
        ("0x10", "'0x10': expected a whole number"),
    ],
)
def test_count_refuses_everything_else(text, message):
    with pytest.raises(argparse.ArgumentTypeError) as exc:
        count()(text)
    assert message in str(exc.value)


def test_count_bounds_are_parameters():
    assert count(minimum=0)("0") == 0
    assert count(maximum=10)("10") == 10
    with pytest.raises(argparse.ArgumentTypeError, match="expected at most 10"):
        count(maximum=10)("11")
    assert MAX_COUNT == 10**9


COUNT_OPTIONS = {
    "learn": ["--steps", "--episode-length"],
    "pomdp": ["--episodes", "--horizon"],
    "irl": ["--demos"],
    "scaling": ["--max-goals", "--repeats"],
}


def test_every_count_option_uses_the_shared_type():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for command, flags in COUNT_OPTIONS.items():
        actions = {s: a for a in sub.choices[command]._actions for s in a.option_strings}
        for flag in flags:
            assert getattr(actions[flag].type, "__name__", "") == "count", (command, flag)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["learn", "stochastic", "--algo", "td0", "--steps", "1e30"],
            "mdpkit learn: error: --steps is 1e30, expected at most 1_000_000_000_000",
        ),
        (["pomdp", "--episodes", "²"], "mdpkit pomdp: error: --episodes '²': expected a whole"),
        (
            ["pomdp", "--horizon", "1e300"],
            "mdpkit pomdp: error: --horizon is 1e300, expected at most",
        ),
        (["irl", "deterministic", "--demos", "2.5"], "mdpkit irl: error: --demos '2.5'"),
        (["scaling", "--repeats", "1e10"], "mdpkit scaling: error: --repeats is 1e10"),
    ],
)
def test_bad_counts_are_one_line_usage_errors(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(message)
