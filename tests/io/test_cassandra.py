"""Cassandra .POMDP / .MDP reader and writer: real files, one test per rule, errors, fuzzing."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mdpkit
from mdpkit.errors import MDPKitError, ParseError, ValidationError
from mdpkit.io import (
    format_mdp,
    format_pomdp,
    parse_mdp,
    parse_pomdp,
    read_mdp,
    read_model,
    read_pomdp,
    write_mdp,
    write_pomdp,
)
from mdpkit.io.cassandra import MAX_ENTRIES, _Transitions

REPO = Path(__file__).resolve().parents[2]
DATA = REPO.parent / "shared" / "data" / "pomdp"
FILES = sorted(DATA.glob("*.POMDP")) if DATA.is_dir() else []
NO_DATA = pytest.mark.skip(reason=f"shared POMDP data folder not found at {DATA}")
FILE_PARAMS = [pytest.param(f, id=f.name) for f in FILES] or [pytest.param(None, marks=NO_DATA)]

HEAD = "discount: 0.9\nvalues: reward\nstates: 2\nactions: 1\nobservations: 1\n"
MDP_HEAD = "discount: 0.9\nvalues: reward\nstates: 3\nactions: 2\n"
#: A two-state POMDP: states l r, actions stay go, observations hear see.
NAMED = "discount: 0.9\nvalues: reward\nstates: l r\nactions: stay go\nobservations: hear see\n"


def data_file(name: str) -> Path:
    path = DATA / name
    if not path.is_file():
        pytest.skip(f"{path} not found")
    return path


def error(text: str, parse=parse_pomdp) -> str:
    with pytest.raises(ParseError) as info:
        parse(text)
    return str(info.value)


def named(body: str) -> mdpkit.POMDP:
    return parse_pomdp(NAMED + body)


BASE = "T: * identity\nO: * uniform\n"


# ------------------------------------------------------------------------- real files
def test_all_real_files_are_found():
    if not DATA.is_dir():
        pytest.skip(f"shared POMDP data folder not found at {DATA}")
    assert len(FILES) >= 14


@pytest.mark.parametrize("path", FILE_PARAMS)
def test_every_real_file_loads(path):
    m = read_pomdp(path)
    assert isinstance(m, mdpkit.POMDP)
    S, A = m.n_states, m.n_actions
    np.testing.assert_allclose(m.mdp.P.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(m.O.sum(axis=2), np.ones((S, A)), atol=1e-12)
    assert abs(m.start.sum() - 1.0) < 1e-12
    assert np.isfinite(m.mdp.r).all() and 0.0 <= m.gamma <= 1.0


def test_tiger_numbers():
    m = read_pomdp(data_file("tiger.95.POMDP"))
    assert (m.n_states, m.n_actions, m.n_observations, m.gamma) == (2, 3, 2, 0.95)
    assert m.mdp.state_labels == ("tiger-left", "tiger-right")
    assert m.mdp.action_labels == ("listen", "open-left", "open-right")
    assert m.observation_labels == ("tiger-left", "tiger-right")
    np.testing.assert_array_equal(m.mdp.r, [[-1.0, -100.0, 10.0], [-1.0, 10.0, -100.0]])
    np.testing.assert_allclose(m.O[:, 0], [[0.85, 0.15], [0.15, 0.85]])
    np.testing.assert_allclose(m.O[:, 1], 0.5)
    np.testing.assert_array_equal(m.mdp.dense_P()[:, 0], np.eye(2))
    np.testing.assert_allclose(m.mdp.dense_P()[:, 1:], 0.5)
    np.testing.assert_array_equal(m.start, [0.5, 0.5])


def test_tiger_aaai_has_uniform_start_when_absent():
    m = read_pomdp(data_file("tiger.aaai.POMDP"))
    assert m.gamma == 0.75
    np.testing.assert_array_equal(m.start, [0.5, 0.5])


def test_hallway_start_is_renormalised():
    m = read_pomdp(data_file("hallway.POMDP"))
    assert (m.n_states, m.n_actions, m.n_observations) == (60, 5, 21)
    assert abs(m.start.sum() - 1.0) < 1e-15
    assert m.start[0] / m.start[1] == pytest.approx(0.017865 / 0.017857, rel=1e-12)
    np.testing.assert_array_equal(m.start[56:], 0.0)
    # R: * : * : 56..59 : * 1 is the probability of stepping into a goal
    np.testing.assert_allclose(m.mdp.r, m.mdp.dense_P()[:, :, 56:].sum(axis=2), rtol=1e-12)


def test_1d_rows_of_0_333333_are_accepted_and_renormalised():
    m = read_pomdp(data_file("1d.POMDP"))
    P = m.mdp.dense_P()
    goal = m.mdp.state_labels.index("goal")
    np.testing.assert_allclose(P[goal, :, :3], 1 / 3, rtol=1e-15)
    np.testing.assert_array_equal(m.mdp.r[:, 0], [0, 0, 1, 0])  # w0 from "right" reaches goal
    np.testing.assert_array_equal(m.mdp.r[:, 1], [0, 1, 0, 0])


def test_concert_discount_one_and_rewards():
    m = read_pomdp(data_file("concert.POMDP"))
    assert m.gamma == 1.0
    np.testing.assert_array_equal(m.mdp.r, [[-10, 0, 0], [-10, -4, 0]])


def test_rewards_on_next_state_are_expected_over_T():
    ejs = read_pomdp(data_file("ejs1.POMDP"))
    assert ejs.mdp.r[0, 0] == pytest.approx(0.81 * 1 + 0.18 * 0.5 + 0.01 * 0.25, rel=1e-12)
    np.testing.assert_allclose(ejs.mdp.r[:, 2], [-0.5, -1.5, -2.5])
    np.testing.assert_allclose(ejs.mdp.r[:, 3], -2.0)
    shuttle = read_pomdp(data_file("shuttle.95.POMDP"))
    assert shuttle.mdp.r[3, 2] == pytest.approx(0.7 * 10)  # R: Backup : 3 : 0 : * 10
    assert shuttle.mdp.r[1, 1] == shuttle.mdp.r[6, 1] == -3.0
    np.testing.assert_array_equal(np.flatnonzero(shuttle.mdp.r), [4, 11, 19])


def test_parr95_start_include_is_a_point_mass():
    m = read_pomdp(data_file("parr95.95.POMDP"))
    np.testing.assert_array_equal(m.start, [1, 0, 0, 0, 0, 0, 0])


def test_network_single_entries_and_wildcard_rows():
    m = read_pomdp(data_file("network.POMDP"))
    P = m.mdp.dense_P()
    np.testing.assert_array_equal(P[:, 3, 0], 1.0)  # T: reboot : * : s000 1.0
    assert P[0, 0, :4].tolist() == [0.5, 0.3, 0.1, 0.1]
    assert m.mdp.r[3, 0] == pytest.approx(40.000004, rel=1e-14)
    assert m.mdp.r[0, 3] == pytest.approx(-40.0, rel=1e-14)


# -------------------------------------------------------------------- lexical rules
def test_comments_anywhere():
    text = (
        "# header\ndiscount: 0.9 # after a number\nvalues: reward\nstates: 2 # count\n"
        "actions: 1\nobservations: 1\nT: 0 # before the matrix\n1 0 # row 0\n0 1\n"
        "O: 0 uniform\n# last line, no newline"
    )
    np.testing.assert_array_equal(parse_pomdp(text).mdp.dense_P()[:, 0], np.eye(2))


def test_line_breaks_anywhere():
    text = HEAD + "T: 0 : 0 0.25 0.75\nT: 0 : 1 0.5 0.5\nO: 0 uniform\nR: 0 : 1 : * : * 2\n"
    one_line = parse_pomdp(" ".join(text.split()))
    one_per_line = parse_pomdp("\n".join(text.split()))
    crlf = parse_pomdp(text.replace("\n", "\r\n\t"))
    for m in (one_per_line, crlf):
        np.testing.assert_array_equal(m.mdp.dense_P(), one_line.mdp.dense_P())
        np.testing.assert_array_equal(m.mdp.r, one_line.mdp.r)
    assert one_line.mdp.r[1, 0] == 2.0


def test_float_forms_1_dot_and_exponent_are_accepted():
    m = parse_pomdp(HEAD + "T: 0 : 0 1. 0e0\nT: 0 : 1 0.0 1E0\nO: 0 10e-1 1\n")
    np.testing.assert_array_equal(m.mdp.dense_P()[:, 0], np.eye(2))
    m = parse_pomdp(HEAD + "T: 0 : 0 1.e0 0\nT: 0 : 1 0 1.0e+0\nO: 0 1 1\n")
    np.testing.assert_array_equal(m.mdp.dense_P()[:, 0], np.eye(2))


def test_leading_point_is_a_lexer_error_at_the_character():
    msg = error(HEAD + "T: 0 : 0 .5 .5\n")
    assert msg.startswith("<string>:6:10: expected a number, a name")
    assert msg.endswith("got '.'")
    assert "write 0.5" in msg


def test_illegal_character_is_reported_at_its_column():
    msg = error(HEAD + "T: 0 identity\nO: 0 uniform,\n")
    assert msg.startswith("<string>:7:13: expected a number, a name") and msg.endswith("got ','")


def test_identifiers_may_contain_dashes_and_underscores():
    m = parse_pomdp(
        "discount: 0.9 values: reward states: tiger-left x_1 a-b-c actions: go-on\n"
        "observations: 1\nT: go-on identity\nT: go-on : a-b-c : x_1 1\nT: go-on : a-b-c : a-b-c 0"
        "\nO: go-on uniform\nR: go-on : a-b-c : * : * -1\n"
    )
    assert m.mdp.state_labels == ("tiger-left", "x_1", "a-b-c")
    assert m.mdp.dense_P()[2, 0, 1] == 1.0 and m.mdp.r[2, 0] == -1.0


def test_names_are_case_sensitive_and_keywords_are_reserved():
    m = parse_pomdp(NAMED.replace("l r", "t T2") + BASE)
    assert m.mdp.state_labels == ("t", "T2")
    assert error(NAMED.replace("l r", "l start") + BASE).startswith("<string>:3:")


def test_signs_are_allowed_on_rewards_and_discount():
    rewards = "R: 0 : 0 : * : * +2\nR: 0 : 1 : * : * - 3"
    m = parse_pomdp(HEAD.replace("0.9", "+0.5") + BASE + rewards)
    assert m.gamma == 0.5
    np.testing.assert_array_equal(m.mdp.r[:, 0], [2.0, -3.0])


def test_signed_probability_is_rejected_with_its_text():
    assert error(HEAD + "T: 0 : 0 -0.5 1.5\n") == (
        "<string>:6:10: expected a probability, got '-0.5'"
    )
    assert error(HEAD + "T: 0 identity\nO: 0 : 0 : 0 +1\n") == (
        "<string>:7:14: expected a probability, got '+1'"
    )


def test_huge_number_is_rejected():
    assert error(HEAD + BASE + "R: 0 : 0 : 0 : 0 1e999") == (
        "<string>:8:18: expected a finite number, got '1e999'"
    )


# ------------------------------------------------------------------------- preamble
def test_preamble_lines_in_any_order():
    text = "observations: 1\nactions: 1\nstates: 2\nvalues: reward\ndiscount: 0.5\n" + BASE
    m = parse_pomdp(text)
    assert (m.n_states, m.n_actions, m.n_observations, m.gamma) == (2, 1, 1, 0.5)


@pytest.mark.parametrize("word", ["discount", "values", "states", "actions"])
def test_missing_preamble_line_is_an_error(word):
    text = "".join(line + "\n" for line in HEAD.splitlines() if not line.startswith(word))
    msg = error(text + BASE)
    assert msg == f"<string>:5:1: expected a '{word}:' line in the preamble, got 'T'"


def test_discount_one_is_valid_and_above_one_or_negative_is_not():
    assert parse_pomdp(HEAD.replace("0.9", "1") + BASE).gamma == 1.0
    assert error(HEAD.replace("0.9", "1.5")) == (
        "<string>:1:11: expected a discount from 0 to 1, got '1.5'"
    )
    assert error(HEAD.replace("0.9", "-0.5")) == (
        "<string>:1:11: expected a discount from 0 to 1, got '-0.5'"
    )


def test_values_cost_negates_rewards():
    text = NAMED + BASE + "R: go : r : * : * 3\n"
    assert parse_pomdp(text).mdp.r[1, 1] == 3.0
    cost = parse_pomdp(text.replace("values: reward", "values: cost")).mdp.r
    np.testing.assert_array_equal(cost, [[0.0, 0.0], [0.0, -3.0]])


def test_counts_give_index_labels():
    m = parse_pomdp(HEAD.replace("actions: 1", "actions: 3") + BASE)
    assert m.mdp.state_labels == ("0", "1") and m.mdp.action_labels == ("0", "1", "2")
    assert m.observation_labels == ("0",)


def test_preamble_errors():
    assert error(HEAD.replace("states: 2", "states: 0")) == (
        "<string>:3:9: expected a positive number of states, got '0'"
    )
    assert error(NAMED.replace("l r", "l r l")) == (
        "<string>:3:13: expected distinct state names, got 'l' twice"
    )
    assert error(HEAD + "states: 3\n") == (
        "<string>:6:1: expected a single 'states:' line, got a second 'states'"
    )
    assert error(HEAD.replace("reward", "rewards")) == (
        "<string>:2:9: expected 'reward' or 'cost', got 'rewards'"
    )


def test_repeated_discount_and_values_lines_the_last_wins():
    m = parse_pomdp(HEAD + "discount: 0.5\nvalues: cost\n" + BASE + "R: 0 : 0 : * : * 1")
    assert m.gamma == 0.5 and m.mdp.r[0, 0] == -1.0


def test_integers_too_long_for_any_size_are_errors_not_crashes():
    digits = "9" * 5000
    assert error(HEAD.replace("states: 2", f"states: {digits}")).startswith(
        "<string>:3:9: expected at most"
    )
    assert error(HEAD + f"T: {digits} identity").startswith(
        "<string>:6:4: expected an action index from 0 to 0"
    )


def test_preamble_after_entries_is_an_error():
    assert error(HEAD + BASE + "discount: 0.5\n").startswith(
        "<string>:8:1: expected a 'T:', 'O:' or 'R:' entry (the preamble must come before"
    )


# ---------------------------------------------------------------------- references
def test_names_and_indices_are_interchangeable():
    by_name = named(
        "T: go : l : r 1\nT: go : r : r 1\nT: stay identity\nO: * : r : see 1\n"
        "O: * : l : hear 1\nR: go : l : r : see 5\n"
    )
    by_index = named(
        "T: 1 : 0 : 1 1\nT: 1 : 1 : 1 1\nT: 0 identity\nO: * : 1 : 1 1\n"
        "O: * : 0 : 0 1\nR: 1 : 0 : 1 : 1 5\n"
    )
    np.testing.assert_array_equal(by_name.mdp.dense_P(), by_index.mdp.dense_P())
    np.testing.assert_array_equal(by_name.O, by_index.O)
    np.testing.assert_array_equal(by_name.mdp.r, by_index.mdp.r)
    assert by_name.mdp.r[0, 1] == 5.0


def test_unknown_names_and_indices_out_of_range():
    assert error(NAMED + "T: go : x : l 1") == (
        "<string>:6:9: expected a state name or index, got 'x'"
    )
    assert error(NAMED + "T: 2 identity") == (
        "<string>:6:4: expected an action index from 0 to 1, got '2'"
    )
    assert error(HEAD + "T: 0 : s : 0 1") == (
        "<string>:6:8: expected a state index from 0 to 1 (the states have no names), got 's'"
    )
    assert error(NAMED + "T: : identity") == (
        "<string>:6:4: expected an action name, an index or '*', got ':'"
    )


# ------------------------------------------------------------------------- wildcards
@pytest.mark.parametrize(
    ("entries", "P"),
    [
        ("T: * : l : l 0\nT: * : l : r 1", [[[0, 1], [0, 1]], [[0, 1], [0, 1]]]),  # actions
        ("T: go : * : l 0\nT: go : * : r 1", [[[1, 0], [0, 1]], [[0, 1], [0, 1]]]),  # states
        ("T: go : l : * 0.5", [[[1, 0], [0.5, 0.5]], [[0, 1], [0, 1]]]),  # next states
    ],
)
def test_T_wildcards_in_each_position(entries, P):
    m = named("T: * identity\n" + entries + "\nO: * uniform\n")
    np.testing.assert_array_equal(m.mdp.dense_P(), P)


def test_O_wildcards_in_each_position():
    m = named(
        "T: * identity\nO: * : * : * 0.5\nO: * : r : see 0.75\nO: stay : r : hear 0.25"
        "\nO: go : * : hear 1\nO: go : * : see 0\n"
    )
    np.testing.assert_array_equal(m.O[:, 0], [[0.5, 0.5], [0.25, 0.75]])
    np.testing.assert_array_equal(m.O[:, 1], [[1, 0], [1, 0]])


@pytest.mark.parametrize(
    ("entry", "r"),
    [
        ("R: * : l : * : * 2", [[2, 2], [0, 0]]),
        ("R: go : * : * : * 2", [[0, 2], [0, 2]]),
        ("R: * : * : r : * 2", [[0, 2], [2, 2]]),  # stay keeps the state, go leads to r
        ("R: * : * : * : see 2", [[0.5, 0.5], [0.5, 0.5]]),  # see has probability 1/4
    ],
)
def test_R_wildcards_in_each_position(entry, r):
    m = named(
        "T: stay identity\nT: go : * : r 1\nO: * : * : see 0.25\nO: * : * : hear 0.75\n"
        + entry
        + "\n"
    )
    np.testing.assert_allclose(m.mdp.r, r, rtol=1e-15)


# ---------------------------------------------------- uniform, identity, reset, forms
def test_uniform_identity_and_reset():
    m = named(
        "start: 0.2 0.8\nT: stay identity\nT: go uniform\nT: go : r reset\n"
        "O: stay uniform\nO: go : l uniform\nO: go : r 1 0\n"
    )
    P = m.mdp.dense_P()
    np.testing.assert_array_equal(P[:, 0], np.eye(2))
    np.testing.assert_array_equal(P[0, 1], [0.5, 0.5])
    np.testing.assert_allclose(P[1, 1], [0.2, 0.8])
    np.testing.assert_array_equal(m.O[:, 0], 0.5)
    np.testing.assert_array_equal(m.O[:, 1], [[0.5, 0.5], [1, 0]])


def test_T_row_uniform_and_wildcard_row():
    m = named("T: * : * uniform\nO: * uniform\n")
    np.testing.assert_array_equal(m.mdp.dense_P(), 0.5)


@pytest.mark.parametrize(
    "T",
    [
        "T: go : l : l 0.25\nT: go : l : r 0.75\nT: go : r : r 1",
        "T: go : l 0.25 0.75\nT: go : r 0 1",
        "T: go\n0.25 0.75\n0 1",
    ],
    ids=["single", "row", "matrix"],
)
def test_each_T_form(T):
    m = named("T: stay identity\n" + T + "\nO: * uniform\n")
    np.testing.assert_array_equal(m.mdp.dense_P()[:, 1], [[0.25, 0.75], [0, 1]])


@pytest.mark.parametrize(
    "obs",
    [
        "O: go : l : hear 0.25\nO: go : l : see 0.75\nO: go : r : see 1",
        "O: go : l 0.25 0.75\nO: go : r 0 1",
        "O: go\n0.25 0.75\n0 1",
    ],
    ids=["single", "row", "matrix"],
)
def test_each_O_form(obs):
    m = named("T: * identity\nO: stay uniform\n" + obs + "\n")
    np.testing.assert_array_equal(m.O[:, 1], [[0.25, 0.75], [0, 1]])


@pytest.mark.parametrize(
    "R",
    [
        "R: go : l : l : hear 1\nR: go : l : l : see 2\nR: go : l : r : hear 3\n"
        "R: go : l : r : see 4",
        "R: go : l : l 1 2\nR: go : l : r 3 4",
        "R: go : l\n1 2\n3 4",
    ],
    ids=["single", "row", "matrix"],
)
def test_each_R_form(R):
    m = named("T: stay identity\nT: go 0.5 0.5 0 1\nO: * 0.25 0.75 0.5 0.5\n" + R + "\n")
    expected = 0.5 * (0.25 * 1 + 0.75 * 2) + 0.5 * (0.5 * 3 + 0.5 * 4)
    assert m.mdp.r[0, 1] == pytest.approx(expected, rel=1e-15)
    assert m.mdp.r[1, 1] == 0.0 and not m.mdp.r[:, 0].any()


def test_identity_is_not_allowed_for_O():
    assert error(named_text := NAMED + "T: * identity\nO: go identity\n") == (
        "<string>:7:7: expected 2x2 probabilities or 'uniform' ('identity' is not allowed for O)"
        ", got 'identity'"
    )
    assert error(named_text.replace("O: go identity", "O: go : l identity")).startswith(
        "<string>:7:11: expected 2 probabilities or 'uniform'"
    )


def test_identity_in_a_T_row_and_reset_outside_rows_are_errors():
    assert error(NAMED + "T: go : l identity").startswith("<string>:6:11: expected 2 probab")
    assert error(NAMED + "T: go reset").startswith("<string>:6:7: expected 2x2 probabilities")
    assert "'reset' is not allowed for O" in error(NAMED + BASE + "O: go : l reset")
    assert error(NAMED + "start: reset\n").startswith(
        "<string>:6:8: expected start probabilities, 'uniform' or a state name"
    )


def test_R_action_matrix_is_only_for_MDPs():
    assert error(NAMED + BASE + "R: go 1 2 3 4\n") == (
        "<string>:8:7: expected ':' (the 'R: <action> <matrix>' form is only valid in MDP "
        "files), got '1'"
    )
    m = parse_mdp(MDP_HEAD + "T: * identity\nR: 1\n1 2 3\n4 5 6\n7 8 9\n")
    np.testing.assert_array_equal(m.r[:, 1], [1, 5, 9])  # identity: R(s, s)


# ----------------------------------------------------------------------------- start
@pytest.mark.parametrize(
    ("line", "start"),
    [
        ("start: 0.25 0.75", [0.25, 0.75]),
        ("start:\n0.25\n0.75", [0.25, 0.75]),
        ("start: uniform", [0.5, 0.5]),
        ("start: r", [0, 1]),
        ("start include: l r", [0.5, 0.5]),
        ("start include: 1", [0, 1]),
        ("start exclude: l", [0, 1]),
        ("", [0.5, 0.5]),
    ],
)
def test_start_forms(line, start):
    np.testing.assert_array_equal(named(line + "\n" + BASE).start, start)


def test_start_exclude_over_several_states():
    text = NAMED.replace("l r", "a b c d") + "start exclude: a c\n" + BASE
    np.testing.assert_array_equal(parse_pomdp(text).start, [0, 0.5, 0, 0.5])


def test_start_include_takes_no_wildcard():
    assert error(NAMED + "start include: *\n" + BASE) == (
        "<string>:6:16: expected a state name or index, got '*'"
    )


def test_start_index_is_rejected_for_POMDPs():
    msg = error(NAMED.replace("l r", "a b c d e f") + "start: 5\n" + BASE)
    assert msg.startswith("<string>:7:1: expected 6 start probabilities (a single state index")


def test_start_index_and_name_are_accepted_for_MDPs():
    for line in ("start: 2", "start: s2"):
        text = MDP_HEAD.replace("states: 3", "states: s0 s1 s2") + line + "\n"
        m = parse_mdp(text + "T: * : * reset\n")
        np.testing.assert_array_equal(m.dense_P()[:, :, 2], 1.0)


def test_MDP_start_forms_that_are_errors():
    assert error(MDP_HEAD + "start: 0.5 0.5 0\n", parse_mdp).startswith(
        "<string>:5:8: expected a state name or index (an MDP file starts in one state)"
    )
    assert error(MDP_HEAD + "start include: 1\n", parse_mdp).startswith(
        "<string>:5:7: expected ':' (an MDP file starts in one state"
    )
    assert "'reset' needs a 'start: <state>' line" in error(MDP_HEAD + "T: 0 : 0 reset", parse_mdp)


def test_start_must_sum_to_one_and_come_before_entries():
    assert error(named_text := NAMED + "start: 0.5 0.4\n" + BASE) == (
        "<string>:6: start sums to 0.9, expected 1 (tolerance 1e-05)"
    )
    assert error(named_text.replace("start: 0.5 0.4\n", "") + "start: uniform").startswith(
        "<string>:8:1: expected a 'T:', 'O:' or 'R:' entry ('start' must come right after"
    )
    assert error(NAMED + "start exclude: l r\n" + BASE) == (
        "<string>:6: 'start exclude:' excludes every state, expected at least one state left"
    )


# ------------------------------------------------------------------------ MDP files
def test_MDP_file_forms():
    m = parse_mdp(
        MDP_HEAD + "T: * identity\nT: 1 : 0 : 1 1\nT: 1 : 0 : 0 0\n"
        "R: 0 : 0 : * 1\nR: 0 : 1 4 5 6\nR: 1 : 0 : 1 7\nR: 1 : 0 : 0 100\n"
    )
    assert m.n_states == 3 and m.n_actions == 2 and m.action_labels == ("0", "1")
    np.testing.assert_array_equal(m.r, [[1, 7], [5, 0], [0, 0]])


def test_O_entries_are_rejected_in_MDP_files():
    assert error(MDP_HEAD + "T: * identity\nO: 0 uniform\n", parse_mdp) == (
        "<string>:6:1: expected a 'T:' or 'R:' entry (O: entries need an 'observations:' line; "
        "this is an MDP file), got 'O'"
    )


def test_four_field_R_is_rejected_in_MDP_files():
    assert error(MDP_HEAD + "T: * identity\nR: 0 : 0 : 0 : 0 1\n", parse_mdp).startswith(
        "<string>:6:14: expected a number (an MDP file has no observations"
    )


def test_reader_kind_must_match_the_file(tmp_path):
    assert error(MDP_HEAD + "T: * identity\n").startswith(
        "<string>:5:1: expected an 'observations:' line (without it this is an MDP file"
    )
    assert error(HEAD + BASE, parse_mdp).startswith(
        "<string>:5:1: expected no 'observations:' line in an MDP file"
    )
    (tmp_path / "m.MDP").write_text(MDP_HEAD + "T: * identity\n")
    (tmp_path / "p.POMDP").write_text(HEAD + BASE)
    assert isinstance(read_model(tmp_path / "m.MDP"), mdpkit.MDP)
    assert isinstance(read_model(tmp_path / "p.POMDP"), mdpkit.POMDP)
    assert read_mdp(tmp_path / "m.MDP").n_states == 3


# ---------------------------------------------------------------------- semantics
def test_last_entry_wins_for_T_O_and_R():
    m = named(
        "T: * uniform\nT: go : l : l 0\nT: go : l : r 1\nT: stay identity\nT: stay : l : r 0.5\n"
        "T: stay : l : l 0.5\nO: * : * : * 0.5\nO: go : r 1 0\nO: go : r : see 0\n"
        "R: * : * : * : * 1\nR: go : l : * : * 7\nR: * : l : * : * 2\nR: stay : r : * : * 0\n"
    )
    P = m.mdp.dense_P()
    np.testing.assert_array_equal(P[0], [[0.5, 0.5], [0, 1]])
    np.testing.assert_array_equal(P[1], [[0, 1], [0.5, 0.5]])
    np.testing.assert_array_equal(m.O[1, 1], [1, 0])
    np.testing.assert_array_equal(m.mdp.r, [[2, 2], [0, 1]])


def test_a_later_whole_row_replaces_earlier_single_entries():
    m = named(
        "T: * identity\nT: go : l : r 0.5\nT: go : l : l 0.5\nT: go : l 0 1\n"
        "T: go : r : l 1\nT: go : r : r 0\nO: * uniform\n"
    )
    np.testing.assert_array_equal(m.mdp.dense_P()[:, 1], [[0, 1], [1, 0]])


@pytest.mark.parametrize(
    ("row", "ok"),
    [
        ("0.333333 0.666666", True),
        ("0.500004 0.500004", True),
        ("0.3333 0.6666", False),
        ("0.50001 0.50001", False),
    ],
)
def test_row_tolerance_1e5_on_both_sides(row, ok):
    text = NAMED + f"T: * identity\nT: go : l {row}\nO: * uniform\n"
    if ok:
        P = parse_pomdp(text).mdp.dense_P()
        assert P[0, 1].sum() == pytest.approx(1.0, abs=1e-15)
        assert P[0, 1, 1] / P[0, 1, 0] == pytest.approx(
            float(row.split()[1]) / float(row.split()[0]), rel=1e-12
        )
    else:
        total = float(np.sum([float(x) for x in row.split()]))
        assert error(text) == (
            f"<string>:7: T[go, l, :] sums to {total:.10g}, expected 1 (tolerance 1e-05)"
        )


def test_O_rows_and_unset_rows_are_checked():
    assert error(NAMED + "T: * identity\nO: stay uniform\nO: go : l 0.5 0.4\nO: go : r 1 0") == (
        "<string>:8: O[go, l, :] sums to 0.9, expected 1 (tolerance 1e-05)"
    )
    assert error(NAMED + "T: stay identity\nO: * uniform") == (
        "<string>: T[go, l, :] sums to 0, expected 1 (tolerance 1e-05) "
        "(no entry sets this row of T)"
    )


def test_probability_above_one_is_rejected_at_the_token():
    assert error(NAMED + "T: go : l : r 1.5") == (
        "<string>:6:15: expected a probability (a number from 0 to 1), got '1.5'"
    )
    assert error(NAMED + "T: go : l 0 2") == (
        "<string>:6:13: expected a probability (a number from 0 to 1), got '2'"
    )


def test_too_few_and_too_many_entries():
    assert error(NAMED + "T: go\n1 0\n0") == (
        "<string>:8:2: expected a probability (entry 4 of the 4 of this 2x2 T matrix), "
        "got end of file"
    )
    assert error(NAMED + "T: go\n1 0\n0 1 0") == (
        "<string>:8:5: expected the end of this 2x2 T matrix (4 entries), got '0'"
    )
    assert error(NAMED + BASE + "R: go : l : r 1 2 -3") == (
        "<string>:8:19: expected the end of this R row (one value per observation) "
        "(2 entries), got '-'"
    )


def test_expected_reward_matches_a_dense_oracle():
    rng = np.random.default_rng(7)
    for _ in range(20):
        S, A, Z = (int(v) for v in rng.integers(1, 5, size=3))
        T = rng.random((A, S, S)) * (rng.random((A, S, S)) < 0.6) + np.eye(S) * 1e-3
        T /= T.sum(axis=2, keepdims=True)
        Ob = rng.random((A, S, Z)) * (rng.random((A, S, Z)) < 0.7) + 1e-3
        Ob /= Ob.sum(axis=2, keepdims=True)
        R = np.zeros((A, S, S, Z))
        lines = []
        for a in range(A):
            lines.append(f"T: {a} " + " ".join(map(repr, T[a].ravel().tolist())))
            lines.append(f"O: {a} " + " ".join(map(repr, Ob[a].ravel().tolist())))
        for _ in range(12):
            spec = [None if rng.random() < 0.4 else int(rng.integers(n)) for n in (A, S, S, Z)]
            idx = tuple(slice(None) if v is None else v for v in spec)
            text = ["*" if v is None else str(v) for v in spec]
            form = rng.integers(3)
            if form == 0:
                v = float(rng.normal())
                R[idx] = v
                lines.append(f"R: {' : '.join(text)} {v!r}")
            elif form == 1:
                v = rng.normal(size=Z)
                R[idx[:3]] = v
                lines.append(f"R: {' : '.join(text[:3])} " + " ".join(map(repr, v.tolist())))
            else:
                v = rng.normal(size=(S, Z))
                R[idx[:2]] = v
                numbers = " ".join(map(repr, v.ravel().tolist()))
                lines.append(f"R: {' : '.join(text[:2])} {numbers}")
        head = f"discount: 0.5 values: reward states: {S} actions: {A} observations: {Z}\n"
        m = parse_pomdp(head + "\n".join(lines))
        expected = np.einsum("asn,ano,asno->sa", T, Ob, R)
        np.testing.assert_allclose(m.mdp.r, expected, rtol=1e-12, atol=1e-13)


def test_MDP_expected_reward_matches_a_dense_oracle():
    rng = np.random.default_rng(8)
    for _ in range(20):
        S, A = (int(v) for v in rng.integers(1, 5, size=2))
        T = rng.random((A, S, S)) * (rng.random((A, S, S)) < 0.6) + np.eye(S) * 1e-3
        T /= T.sum(axis=2, keepdims=True)
        R = np.zeros((A, S, S))
        lines = [f"T: {a} " + " ".join(map(repr, T[a].ravel().tolist())) for a in range(A)]
        for _ in range(10):
            spec = [None if rng.random() < 0.4 else int(rng.integers(n)) for n in (A, S, S)]
            idx = tuple(slice(None) if v is None else v for v in spec)
            text = ["*" if v is None else str(v) for v in spec]
            form = rng.integers(3)
            if form == 0:
                v = float(rng.normal())
                R[idx] = v
                lines.append(f"R: {' : '.join(text)} {v!r}")
            elif form == 1:
                v = rng.normal(size=S)
                R[idx[:2]] = v
                lines.append(f"R: {' : '.join(text[:2])} " + " ".join(map(repr, v.tolist())))
            else:
                v = rng.normal(size=(S, S))
                R[idx[0]] = v
                lines.append(f"R: {text[0]} " + " ".join(map(repr, v.ravel().tolist())))
        m = parse_mdp(f"discount: 0.5 values: reward states: {S} actions: {A}\n" + "\n".join(lines))
        np.testing.assert_allclose(m.r, np.einsum("asn,asn->sa", T, R), rtol=1e-12, atol=1e-13)


_T_OPS = st.lists(
    st.tuples(
        st.sampled_from(["cell", "row", "uniform", "identity", "matrix"]),
        st.integers(0, 2),
        st.integers(0, 3),
        st.integers(0, 3),
        st.floats(0, 1),
        st.booleans(),
        st.booleans(),
    ),
    max_size=25,
)


@given(_T_OPS)
@settings(max_examples=60, deadline=None)
def test_transition_store_matches_dense_painting(ops):
    A, S = 3, 4
    store, dense = _Transitions(A, S), np.zeros((A, S, S))
    rng = np.random.default_rng(len(ops))
    for kind, a, s, s2, p, all_a, all_s in ops:
        acts = np.arange(A) if all_a else np.array([a])
        states = np.arange(S) if all_s else np.array([s])
        rows = (acts[:, None] * S + states[None, :]).ravel()
        if kind == "cell":
            store.set_cells(int(rows[0]) if rows.size == 1 else rows, s2, p, 1)
            dense.reshape(A * S, S)[rows, s2] = p
        elif kind == "row":
            row = rng.random(S) * (rng.random(S) < 0.5)
            store.set_rows(rows, "row", row, 1)
            dense.reshape(A * S, S)[rows] = row
        elif kind == "uniform":
            store.set_rows(rows, "uniform", None, 1)
            dense.reshape(A * S, S)[rows] = 1 / S
        elif kind == "identity":
            store.set_rows(rows, "identity", None, 1)
            dense.reshape(A * S, S)[rows] = np.eye(S)[rows % S]
        else:
            matrix = rng.random((S, S)) * (rng.random((S, S)) < 0.5)
            store.set_rows(rows, "matrix", matrix, 1)
            dense.reshape(A * S, S)[rows] = matrix[rows % S]
    r, c, v = store.resolve()
    got = np.zeros((A * S, S))
    got[r, c] = v
    np.testing.assert_array_equal(got, dense.reshape(A * S, S))
    assert (v != 0).all() and (np.diff(r * S + c) > 0).all()


def test_size_limit_is_an_error_not_a_memory_blowup():
    msg = error("discount: 0.5 values: reward states: 5000 actions: 2\nT: * uniform", parse_mdp)
    assert msg.startswith("<string>:2:1: expected at most")
    assert "stored probabilities" in msg and str(MAX_ENTRIES) in msg
    assert error("discount: 0.5 values: reward states: 100000 actions: 100000", parse_mdp)


def test_missing_file_is_a_parse_error(tmp_path):
    with pytest.raises(ParseError, match=r"nope\.POMDP: cannot read the file"):
        read_pomdp(tmp_path / "nope.POMDP")


def test_messages_name_the_path_as_given(tmp_path):
    path = tmp_path / "bad.POMDP"
    path.write_text(HEAD + "T: 0 : 0 -0.5 1.5\n")
    with pytest.raises(ParseError) as info:
        read_pomdp(str(path))
    assert str(info.value) == f"{path}:6:10: expected a probability, got '-0.5'"


# -------------------------------------------------------------------------- fuzzing
_VOCAB = [
    "discount",
    "values",
    "states",
    "actions",
    "observations",
    "T",
    "O",
    "R",
    "uniform",
    "identity",
    "reward",
    "cost",
    "start",
    "include",
    "exclude",
    "reset",
    ":",
    "*",
    "+",
    "-",
    "0",
    "1",
    "2",
    "3",
    "0.5",
    "1.",
    "1e0",
    "0.25",
    "-1",
    "7",
    "a",
    "b",
    "x-y",
    "#",
    "\n",
    ".5",
    "1e999",
    "1.5",
    "9" * 40,
]


@given(st.text(max_size=300))
@settings(max_examples=300, deadline=None)
def test_random_text_raises_only_mdpkit_errors(text):
    try:
        model = parse_pomdp(text)
    except MDPKitError as exc:
        assert str(exc).startswith("<string>")
    else:
        assert isinstance(model, mdpkit.POMDP)


@given(st.lists(st.sampled_from(_VOCAB), max_size=80), st.sampled_from([parse_pomdp, parse_mdp]))
@settings(max_examples=400, deadline=None)
def test_random_token_soup_raises_only_mdpkit_errors(words, parse):
    text = "discount: 0.5 values: reward states: 2 actions: 2 " + " ".join(words)
    try:
        model = parse(text)
    except MDPKitError as exc:
        assert str(exc).startswith("<string>")
    else:
        assert isinstance(model, mdpkit.MDP | mdpkit.POMDP)


_MUTATION = st.tuples(
    st.sampled_from(["delete", "duplicate", "replace", "insert_char"]),
    st.integers(0, 10**6),
    st.sampled_from(_VOCAB),
    st.characters(codec="utf-8"),
)


@pytest.mark.skipif(not FILES, reason=f"shared POMDP data folder not found at {DATA}")
@given(st.sampled_from(FILES or [Path("none")]), st.lists(_MUTATION, min_size=1, max_size=4))
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_mutated_real_files_give_a_model_or_an_mdpkit_error(path, mutations):
    text = path.read_text()
    for op, k, word, char in mutations:
        if op == "insert_char":
            pos = k % (len(text) + 1)
            text = text[:pos] + char + text[pos:]
            continue
        parts = re.split(r"(\s+)", text)
        i = 2 * ((k % (len(parts) + 1)) // 2) % max(len(parts), 1)
        if op == "delete":
            parts[i] = ""
        elif op == "duplicate":
            parts[i] = parts[i] + " " + parts[i]
        else:
            parts[i] = word
        text = "".join(parts)
    try:
        model = parse_pomdp(text, filename=path.name)
    except MDPKitError as exc:
        assert str(exc).startswith(path.name)
    else:
        assert_same_pomdp(model, parse_pomdp(format_pomdp(model)))


# ------------------------------------------------------------------------ round trip
def assert_same_pomdp(a: mdpkit.POMDP, b: mdpkit.POMDP, labels: bool = True) -> None:
    assert_same_mdp(a.mdp, b.mdp, labels)
    np.testing.assert_allclose(b.O, a.O, rtol=1e-12, atol=0)
    np.testing.assert_allclose(b.start, a.start, rtol=1e-12, atol=0)
    if labels:
        assert b.observation_labels == a.observation_labels


def assert_same_mdp(a: mdpkit.MDP, b: mdpkit.MDP, labels: bool = True) -> None:
    assert b.gamma == a.gamma
    np.testing.assert_allclose(b.dense_P(), a.dense_P(), rtol=1e-12, atol=0)
    np.testing.assert_allclose(b.r, a.r, rtol=1e-12, atol=0)
    if labels:
        assert b.state_labels == a.state_labels and b.action_labels == a.action_labels


@pytest.mark.parametrize("path", FILE_PARAMS)
def test_round_trip_of_every_real_file(path, tmp_path):
    m = read_pomdp(path)
    back = read_pomdp(write_pomdp(m, tmp_path / path.name))
    assert_same_pomdp(m, back)


def random_pomdp(rng: np.random.Generator, labels: str) -> mdpkit.POMDP:
    S, A, Z = (int(v) for v in rng.integers(1, 6, size=3))
    P = rng.random((S, A, S)) * (rng.random((S, A, S)) < 0.4)
    P[np.arange(S), :, rng.integers(S, size=S)] += 0.1
    P /= P.sum(axis=2, keepdims=True)
    Ob = rng.random((S, A, Z)) * (rng.random((S, A, Z)) < 0.6) + 1e-9
    Ob /= Ob.sum(axis=2, keepdims=True)
    r = rng.normal(size=(S, A)) * 10.0 ** rng.integers(-3, 4) * (rng.random((S, A)) < 0.8)
    start = rng.random(S)
    names = {
        "names": ([f"s{k}-x" for k in range(S)], [f"act_{k}" for k in range(A)], None),
        "default": (None, None, None),
        "unusable": (
            [f"state {k}" for k in range(S)],
            ["reset"] + [f"a{k}" for k in range(1, A)],
            [f"{k}z" for k in range(Z)],
        ),
    }[labels]
    mdp = mdpkit.MDP(P, r, float(rng.random()), state_labels=names[0], action_labels=names[1])
    return mdpkit.POMDP(mdp, Ob, start=start / start.sum(), observation_labels=names[2])


@pytest.mark.parametrize("labels", ["names", "default", "unusable"])
@pytest.mark.parametrize("seed", range(8))
def test_round_trip_of_random_pomdps(seed, labels, tmp_path):
    m = random_pomdp(np.random.default_rng(seed), labels)
    back = read_pomdp(write_pomdp(m, tmp_path / "m.POMDP"))
    assert_same_pomdp(m, back, labels=labels != "unusable")
    if labels == "unusable":  # fall back to counts: labels become indices
        assert back.mdp.state_labels == tuple(str(k) for k in range(m.n_states))
        assert back.observation_labels == tuple(str(k) for k in range(m.n_observations))


@pytest.mark.parametrize("seed", range(6))
def test_round_trip_of_random_mdps(seed, tmp_path):
    m = random_pomdp(np.random.default_rng(seed), "names").mdp
    back = read_mdp(write_mdp(m, tmp_path / "m.MDP"))
    assert_same_mdp(m, back)
    assert "observations" not in (tmp_path / "m.MDP").read_text()


def test_round_trip_of_a_lab_world_and_sparse_rows(tmp_path):
    world = mdpkit.worlds.lab("stochastic")
    text = format_mdp(world)
    assert re.search(r"^T: N : 0 : 0 ", text, re.M)  # sparse rows: one line per non-zero
    assert "R: NoOp : 15 : * 1.0" in text
    back = parse_mdp(text)
    assert_same_mdp(world, back, labels=False)
    assert back.action_labels == world.action_labels  # N, S, E, W, NoOp are names
    assert back.state_labels[0] == "0" and world.state_labels[0] == "1"  # "1" is no name
    dense = format_pomdp(read_pomdp(data_file("tiger.95.POMDP")))
    assert "T: open-left : tiger-left 0.5 0.5" in dense  # dense rows: one full row


def test_writer_rejects_wrong_types_and_missing_folders(tmp_path):
    with pytest.raises(ValidationError, match="must be an mdpkit.POMDP"):
        write_pomdp(mdpkit.worlds.lab("deterministic"), tmp_path / "x.POMDP")
    with pytest.raises(ValidationError, match="must be an mdpkit.MDP"):
        format_mdp("not a model")
    with pytest.raises(ValidationError, match="does not exist"):
        write_mdp(mdpkit.worlds.lab("deterministic"), tmp_path / "missing" / "x.MDP")
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------- huge declarations and wildcards (issue 10)
@pytest.mark.parametrize(
    ("text", "match"),
    [
        (
            "discount: 0.9 values: reward states: 4000000 actions: 1\nT: 0\n0.5 0.5\n",
            r"<string>:4:1: expected a probability \(entry 3 of the 16000000000000 of this "
            r"4000000x4000000 T matrix\), got end of file",
        ),
        (
            "discount: 0.9 values: reward states: 2000 actions: 2 observations: 2000\n"
            "T: * uniform\nO: 0\n1 0 0\n",
            r"entry 4 of the 4000000 of this 2000x2000 O matrix\), got end of file",
        ),
        (
            "discount: 0.9 values: reward states: 3000 actions: 1\nT: 0 : 0\n1 0\n",
            r"entry 3 of the 3000 of this T row\), got end of file",
        ),
    ],
)
def test_huge_declarations_fail_at_the_missing_token_without_allocating(text, match):
    import tracemalloc

    tracemalloc.start()
    try:
        with pytest.raises(ParseError, match=match):
            parse_model_text(text)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 200 * 2**20  # a 16e12-entry matrix would need 128 TB


def parse_model_text(text: str):
    return parse_pomdp(text) if "observations" in text else parse_mdp(text)


def brute_force_rewards(A: int, S: int, T: np.ndarray, entries) -> np.ndarray:
    """``r[s, a] = sum_s' T[a, s, s'] R(a, s, s')`` with the newest covering entry per cell."""
    r = np.zeros((S, A))
    for a in range(A):
        for s in range(S):
            for s2 in range(S):
                value = 0.0
                for ea, es, es2, v in entries:
                    if ea in ("*", a) and es in ("*", s) and es2 in ("*", s2):
                        value = v
                r[s, a] += T[a, s, s2] * value
    return r


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 4),
    st.integers(1, 4),
    st.lists(
        st.tuples(
            st.one_of(st.just("*"), st.integers(0, 3)),
            st.one_of(st.just("*"), st.integers(0, 3)),
            st.one_of(st.just("*"), st.integers(0, 3)),
            st.integers(-5, 5),
        ),
        min_size=1,
        max_size=12,
    ),
    st.integers(0, 2**32 - 1),
)
def test_wildcard_rewards_match_a_brute_force_newest_wins_reading(A, S, raw, seed):
    rng = np.random.default_rng(seed)
    T = rng.random((A, S, S)) * (rng.random((A, S, S)) < 0.7) + np.eye(S)[None] * 0.1
    T /= T.sum(axis=2, keepdims=True)
    entries = [
        tuple(x if x == "*" else x % n for x, n in zip(e[:3], (A, S, S), strict=True))
        + (float(e[3]),)
        for e in raw
    ]
    lines = ["discount: 0.9", "values: reward", f"states: {S}", f"actions: {A}"]
    for a in range(A):
        for s in range(S):
            lines.append(f"T: {a} : {s} " + " ".join(repr(float(p)) for p in T[a, s]))
    lines += [f"R: {a} : {s} : {s2} {v!r}" for a, s, s2, v in entries]
    m = parse_mdp("\n".join(lines) + "\n")
    expected = brute_force_rewards(A, S, np.asarray(m.dense_P()).transpose(1, 0, 2), entries)
    np.testing.assert_allclose(m.r, expected, rtol=1e-12, atol=1e-12)


def test_two_million_actions_and_wildcard_rewards_read_in_proportion():
    lines = ["discount: 0.9", "values: reward", "states: 2", "actions: 200000", "T: * identity"]
    lines += [f"R: * : {k % 2} : * {k}" for k in range(200)]
    m = parse_mdp("\n".join(lines) + "\n")
    assert m.n_actions == 200_000
    np.testing.assert_array_equal(m.r[0], np.full(200_000, 198.0))
    np.testing.assert_array_equal(m.r[1], np.full(200_000, 199.0))
