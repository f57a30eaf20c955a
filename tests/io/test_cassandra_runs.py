"""Cassandra reader: runs of simple lines read in bulk agree with the token-by-token reader.

Every file is read twice, with runs converted in bulk (``_MIN_RUN = 1``, so that even a
single simple line is a run) and with the bulk path switched off (``_MIN_RUN`` above every
run's length): the
models must be identical array for array, and an error must be the same message, naming the
same line and column.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import threading
import tracemalloc
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mdpkit.errors import MDPKitError, ParseError
from mdpkit.io import cassandra, format_mdp, parse_mdp, parse_pomdp, read_mdp, read_pomdp
from mdpkit.io._lexer import stretches


@contextlib.contextmanager
def reader(fast: bool, min_run: int = 1) -> Iterator[None]:
    saved = cassandra._MIN_RUN
    cassandra._MIN_RUN = min_run if fast else sys.maxsize
    try:
        yield
    finally:
        cassandra._MIN_RUN = saved


def outcome(text: str, pomdp: bool):
    parse = parse_pomdp if pomdp else parse_mdp
    try:
        return parse(text)
    except MDPKitError as exc:
        return str(exc)


def same(a, b) -> None:
    if isinstance(a, str) or isinstance(b, str):
        assert a == b
        return
    ma, mb = (a.mdp, b.mdp) if hasattr(a, "mdp") else (a, b)
    for x, y in ((ma.P.data, mb.P.data), (ma.P.indices, mb.P.indices), (ma.P.indptr, mb.P.indptr)):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(ma.r, mb.r)
    assert ma.gamma == mb.gamma
    assert ma.state_labels == mb.state_labels and ma.action_labels == mb.action_labels
    if hasattr(a, "mdp"):
        np.testing.assert_array_equal(a.O, b.O)
        np.testing.assert_array_equal(a.start, b.start)


def both(text: str, pomdp: bool = False):
    with reader(True):
        fast = outcome(text, pomdp)
    with reader(False):
        slow = outcome(text, pomdp)
    same(fast, slow)
    return fast


# ------------------------------------------------------------------- random files
STATES = ["s0", "s1", "s2"]
ACTIONS = ["go", "stay"]
OBS = ["z0", "z1"]


def ref(draw, names, *, star=False, bad=False):
    choices = ["name", "index"] + (["star"] if star else []) + (["bad"] if bad else [])
    kind = draw(st.sampled_from(choices))
    k = draw(st.integers(0, len(names) - 1))
    if kind == "name":
        return names[k]
    if kind == "index":
        return draw(st.sampled_from([str(k), "0" + str(k)]))
    if kind == "star":
        return "*"
    return draw(st.sampled_from(["nope", str(len(names)), "9" * 30]))


PROBS = ["0.5", "0.25", "1", "1.", "0", "0.0", "2.5e-1", "1e0", "0.333333", "1.5", "1e999"]
VALUES = ["1", "-2.5", "+3", "- 4", "0.0", "-0", "7e2", "1e999"]
SPACE = st.sampled_from([" ", "  ", "\t", " \r"])


@st.composite
def line(draw, pomdp: bool):
    sp = draw(SPACE)
    bad = draw(st.integers(0, 9)) == 0
    forms = ["T", "T", "T", "R", "R", "Trow", "Tstar", "Tuniform", "other"]
    form = draw(st.sampled_from(forms + (["O", "O", "Orow", "Orow"] if pomdp else [])))
    comment = draw(st.sampled_from(["", "", " # note", "#x"]))
    if form == "O":  # O: a : s' : o p
        a, s, o = (ref(draw, n, bad=bad) for n in (ACTIONS, STATES, OBS))
        return f"O{sp}:{sp}{a} : {s}{sp}:{o}{sp}{draw(st.sampled_from(PROBS))}{comment}"
    if form == "Orow":  # O: a : s' p_1 .. p_Z, now and then of another length or not a row
        a, s = ref(draw, ACTIONS, bad=bad), ref(draw, STATES)
        row = draw(st.sampled_from(["0.5 0.5", "1 0", "0\t1.", "0.25 0.75", "1.5 0", "1", "0 0 1"]))
        row = draw(st.sampled_from([row, row, "uniform", "- 0.5 0.5", "1e999 0"]))
        return f"O: {a} : {s}{sp}{row}{comment}"
    if form == "T":
        a, s, s2 = (ref(draw, n, bad=bad) for n in (ACTIONS, STATES, STATES))
        return f"T{sp}:{sp}{a} : {s}{sp}:{s2}{sp}{draw(st.sampled_from(PROBS))}{comment}"
    if form == "R":
        a, s = ref(draw, ACTIONS, bad=bad), ref(draw, STATES)
        s2 = ref(draw, STATES, star=True)
        v = draw(st.sampled_from(VALUES))
        four = pomdp != (draw(st.integers(0, 9)) == 0)  # now and then the other file's form
        o = f" : {ref(draw, OBS, star=True)}" if four else ""
        return f"R: {a} : {s} : {s2}{o} {v}{comment}"
    if form == "Trow":
        a, s = ref(draw, ACTIONS, star=True), ref(draw, STATES, star=True)
        row = draw(st.sampled_from(["0.5 0.5 0", "1 0 0", "0 0 1", "uniform", "0.2 0.2"]))
        return f"T: {a} : {s} {row}"
    if form == "Tstar":
        a, s = ref(draw, ACTIONS, star=True), ref(draw, STATES, star=True)
        return f"T: {a} : {s} : {ref(draw, STATES, star=True)} {draw(st.sampled_from(PROBS))}"
    if form == "Tuniform":
        return (
            f"T: {ref(draw, ACTIONS, star=True)} {draw(st.sampled_from(['uniform', 'identity']))}"
        )
    return draw(
        st.sampled_from(["", "# comment", "R: * : * : * : * 1" if pomdp else "R: * : 1 2 3", "0.5"])
    )


@st.composite
def model_file(draw):
    pomdp = draw(st.booleans())
    head = "discount: 0.9\nvalues: reward\n"
    head += "states: " + draw(st.sampled_from([" ".join(STATES), "3"])) + "\n"
    head += "actions: " + " ".join(ACTIONS) + "\n"
    if pomdp:
        head += "observations: " + " ".join(OBS) + "\nO: * uniform\n"
    base = draw(st.sampled_from(["T: * identity\n", "T: * uniform\n", ""]))
    lines = draw(st.lists(line(pomdp), max_size=30))
    end = draw(st.sampled_from(["\n", "", "\n\n"]))
    return head + base + "\n".join(lines) + end, pomdp


@given(model_file())
@settings(max_examples=400, deadline=None)
def test_runs_read_in_bulk_equal_the_token_by_token_reading(case):
    text, pomdp = case
    both(text, pomdp)


def runs_of(text, min_run):
    """Kinds of the runs of at least ``min_run`` lines, the whole text scanned at once."""
    return [k for k, _, _, lines in stretches(text) if lines >= min_run]


def test_the_switch_really_takes_the_bulk_path():
    text = "discount: 0.9 values: reward states: 3 actions: 1\n" + "T: 0 : 0 : 0 1\n" * 20
    assert runs_of(text, 16) == ["T"]
    with reader(True, 16):
        parser = cassandra._Parser(text, "<string>", "mdp")
    assert len(parser.kinds) < 20  # the run is one placeholder token, not 160 tokens


# ---------------------------------------------------- errors inside and after runs
HEAD = "discount: 0.9\nvalues: reward\nstates: a b c\nactions: x y\n"
RUN = "".join(f"T: x : {s} : {s} 1.0\nT: y : {s} : a 1.0\n" for s in "abc")


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        ("T: x : b : d 1.0", r"<string>:8:12: expected a state name or index, got 'd'"),
        ("T: x : b : 3 1.0", r"<string>:8:12: expected a state index from 0 to 2, got '3'"),
        ("T: z : b : a 1.0", r"<string>:8:4: expected an action name or index, got 'z'"),
        ("T: x : b : a 1.5", r"<string>:8:14: expected a probability \(a number from 0 to 1\)"),
        ("T: x : b : a 1e999", r"<string>:8:14: expected a probability"),
        ("R: x : b : a 1e999", r"<string>:8:14: expected a finite number, got '1e999'"),
        ("R: x : b : a : a 1", r"<string>:8:14: expected a number \(an MDP file has no obs"),
        ("T: x : b : a 0.5", r"<string>:14: T\[x, b, :\] sums to 1.5, expected 1"),
    ],
)
def test_a_bad_line_inside_a_run_is_reported_at_its_line_and_column(bad, match):
    text = HEAD + RUN[:-1].replace("\nT: y : b", "\n" + bad + "\nT: y : b", 1) + "\n" + RUN
    lines = text.splitlines()
    assert lines[7] == bad  # line 8 of the file, inside a run of simple lines
    with reader(True, 2):
        fast = outcome(text, False)
    with reader(False):
        slow = outcome(text, False)
    assert fast == slow
    with pytest.raises(ParseError, match=match), reader(True, 2):
        parse_mdp(text)


@pytest.mark.parametrize(
    ("tail", "max_entries", "expected", "exact"),
    [
        # a row-sum error names the line of the run's last entry of that row
        (
            "T: x : c : a 0.5\n" * 3,
            None,
            "<string>:13: T[x, c, :] sums to 1.5, expected 1 (tolerance 1e-05)",
            True,
        ),
        # a number after a run of R lines ends that entry
        (
            "R: x : a : * 1\nR: x : b : * 2\n3\n",
            None,
            "<string>:13:1: expected the end of this R entry (1 entries), got '3'",
            True,
        ),
        # the entry limit is reached at the same line
        ("", 4, "<string>:9:1: expected at most 4 stored probabilities", False),
        # lexer errors after a run keep their position
        ("T: x : a : a @\n", None, "<string>:11:14: expected a number, a name", False),
    ],
)
def test_errors_after_or_across_a_run_name_the_same_place_both_ways(
    monkeypatch, tail, max_entries, expected, exact
):
    if max_entries is not None:
        monkeypatch.setattr(cassandra, "MAX_ENTRIES", max_entries)
    text = HEAD + RUN + tail
    with reader(True, 2):
        msg = outcome(text, False)
    assert msg == expected if exact else msg.startswith(expected)
    with reader(False):
        assert outcome(text, False) == msg


def test_written_files_read_back_the_same_both_ways(tmp_path):
    import mdpkit

    world = mdpkit.worlds.grid(["." * 12] * 11 + ["." * 11 + "G"])
    path = tmp_path / "g.MDP"
    path.write_text(format_mdp(world))
    with reader(True, 16):
        fast = read_mdp(path)
    with reader(False):
        slow = read_mdp(path)
    same(fast, slow)
    np.testing.assert_allclose(fast.dense_P(), world.dense_P(), rtol=1e-12, atol=0)


def test_non_utf8_bytes_are_replaced_as_before(tmp_path):
    path = tmp_path / "bad.MDP"
    path.write_bytes(HEAD.encode() + RUN.encode() + b"# caf\xe9\nT: x : a : a \xe9\n")
    with pytest.raises(ParseError, match=r"bad\.MDP:12:14: expected .* got '\ufffd'"):
        read_mdp(path)


# ------------------------------------------------------ files read block by block
@contextlib.contextmanager
def blocks_of(size: int) -> Iterator[None]:
    saved = cassandra._RUN_CHUNK
    cassandra._RUN_CHUNK = size
    try:
        yield
    finally:
        cassandra._RUN_CHUNK = saved


def read_outcome(path, pomdp: bool):
    try:
        return (read_pomdp if pomdp else read_mdp)(path)
    except MDPKitError as exc:
        return str(exc).replace(str(path), "<string>")


@given(model_file(), st.sampled_from([1, 5, 23, 64, 4096]))
@settings(max_examples=200, deadline=None)
def test_a_file_read_in_small_blocks_reads_as_its_text(case, size):
    """Runs split across blocks are joined: same model, same message, line and column."""
    text, pomdp = case
    with reader(True, 2):
        whole = outcome(text, pomdp)
        expected = runs_of(text, 2)
        with blocks_of(size):
            assert [k for k, *_ in cassandra._Source(text).stretches(2)] == expected
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / "m.POMDP"
                path.write_text(text)
                same(read_outcome(path, pomdp), whole)


def test_a_line_longer_than_a_block_is_one_block():
    text = "#" + "x" * 99 + "\n" + "T: 0 : 0 : 0 1\n" * 3 + "T: 0 : 0 : 0 1"  # 15 per line
    source = cassandra._Source(text)
    got = list(source.blocks(0, len(text), 16))
    assert "".join(b for _, b in got) == text
    assert [off for off, _ in got] == [0, 101, 116, 131, 146]


def test_a_file_that_shrinks_while_it_is_read_is_an_error(tmp_path):
    path = tmp_path / "g.MDP"
    path.write_text(HEAD + RUN)
    with open(path, "rb") as f:
        source = cassandra._FileSource(f, path.stat().st_size + 10, str(path))
        with pytest.raises(ParseError, match=r"g\.MDP: the file changed while it was read"):
            cassandra._Parser(source, str(path), "mdp").parse()


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes here")
def test_a_pipe_is_read_whole(tmp_path):
    path = tmp_path / "pipe.MDP"
    os.mkfifo(path)
    writer = threading.Thread(target=path.write_text, args=(HEAD + RUN,))
    writer.start()
    try:
        m = read_mdp(path)
    finally:
        writer.join()
    same(m, parse_mdp(HEAD + RUN))


def test_reading_holds_neither_the_file_nor_a_second_model(tmp_path):
    """Peak traced memory of a read stays under 4x the model (issue 10, item 4).

    The file (5 MB) is bigger than that bound, so it cannot be held whole; nor can the
    model's arrays be copied by the constructor on top of the entries being converted.
    """
    import mdpkit

    world = mdpkit.worlds.grid(["." * 100] * 99 + ["." * 99 + "G"])
    path = tmp_path / "g.MDP"
    path.write_text(format_mdp(world))
    with blocks_of(1 << 16):
        tracemalloc.start()
        try:
            m = read_mdp(path)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
    model = m.P.data.nbytes + m.P.indices.nbytes + m.P.indptr.nbytes + m.r.nbytes
    assert path.stat().st_size > 1.5 * model
    assert peak < 4 * model, (peak / model, model)
    assert abs(m.P - world.P).max() <= 1e-12  # sparse: the dense P would take 4 GB


def test_a_pomdp_read_holds_under_3x_its_model(tmp_path, monkeypatch):
    """Peak traced memory of a ``.POMDP`` read stays under 3x the model (issue 25, item 9).

    A random POMDP with a dense ``O``, written as one ``O: a : s' p_1 .. p_Z`` row per pair:
    read token by token, those rows alone took about 8 times the model.
    """
    import mdpkit
    from mdpkit.testing import random_mdp

    rng = np.random.default_rng(3)
    S, A, Z = 3000, 4, 8
    O = rng.random((S, A, Z))
    O /= O.sum(axis=2, keepdims=True)
    pomdp = mdpkit.POMDP(random_mdp(S, A, 12, rng), O)
    path = tmp_path / "big.POMDP"
    mdpkit.io.write_pomdp(pomdp, path)
    monkeypatch.setattr(cassandra, "_REWARD_SLICE", 1 << 14)  # to scale with the file
    with blocks_of(1 << 16):
        tracemalloc.start()
        try:
            m = read_pomdp(path)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
    P = m.mdp.P
    model = P.data.nbytes + P.indices.nbytes + P.indptr.nbytes + m.mdp.r.nbytes + m.O.nbytes
    assert path.stat().st_size > 2 * model
    assert peak < 3 * model, (peak / model, model)
    np.testing.assert_allclose(m.O, pomdp.O, rtol=1e-12)
    assert abs(P - pomdp.mdp.P).max() <= 1e-12


def test_observation_lines_are_runs():
    head = "discount: 0.9 values: reward states: 3 actions: 1 observations: 2\nT: * identity\n"
    rows = "O: 0 : 0 0.5 0.5\nO: 0 : 1 1 0\nO: 0 : 2 0.25 0.75\n" * 6
    cells = "O: 0 : 0 : 0 0.0 # a comment\nO: 0 : 0 : 1 1.0\n" * 8
    assert runs_of(head + rows + cells, 16) == ["OZ", "O4"]
    with reader(True, 16):
        parser = cassandra._Parser(head + rows + cells, "<string>", "pomdp")
        m = parse_pomdp(head + rows + cells)
    assert len(parser.kinds) < 30  # each run is one placeholder token
    np.testing.assert_array_equal(m.O[:, 0], [[0.0, 1.0], [1, 0], [0.25, 0.75]])
    short = head + "O: 0 : 0 0.5 0.5\n" * 20 + "O: 0 : 1 1\n" + "O: 0 : 1 1 0\n" * 20
    for fast in (True, False):
        with (
            reader(fast, 16),
            pytest.raises(
                ParseError, match=r"<string>:24:1: expected a probability \(entry 2 of the 2"
            ),
        ):
            parse_pomdp(short)


@pytest.mark.parametrize(
    "block",
    [
        "T: a : b : c 0.5\nT:0:1:2 1.\n\tT :x-1: y_2 :\tz 1e-3 \r\n",
        "T: a : b : c 0.5 # a comment: with colons\nT: 0 : 1 : 2 1\n",
        "T: a : b : c 0.5\nT: 0 : 1 : 2\n",  # not a run line: no probability
        "T: a : b : c 0.5\nT: 0 : 1 : 2 3 4\n",
        "T: a : b : c .5\n",
    ],
)
def test_the_fields_of_t_lines_are_the_captures_of_their_pattern(block):
    from mdpkit.io import _lexer

    for data in (block, block.encode()):
        found = _lexer.line_pattern("T", data).findall(data)
        expected = tuple(zip(*found, strict=True)) if len(found) == block.count("\n") else None
        got = _lexer.t_fields(data)
        assert (None if got is None else tuple(map(tuple, got))) == expected
