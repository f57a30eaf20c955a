"""POMDPX reader and writer: real files, the table rules, errors, hostile XML, round trips."""

from __future__ import annotations

import math
import re
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mdpkit
from mdpkit.errors import MDPKitError, ParseError, ValidationError
from mdpkit.io import (
    format_pomdpx,
    parse_pomdpx,
    read_pomdp,
    read_pomdpx,
    terminal_states,
    write_pomdpx,
)
from mdpkit.io import pomdpx as pomdpx_module
from mdpkit.worlds.rocksample import ROCK_LAYOUTS

REPO = Path(__file__).resolve().parents[2]
#: ``shared/`` beside the repository (CI), or beside the folder of work trees.
SHARED = next(
    (p for p in (REPO.parent / "shared", REPO.parent.parent / "shared") if p.is_dir()),
    REPO.parent / "shared",
)
DATA = SHARED / "data" / "pomdpx"
CASSANDRA = SHARED / "data" / "pomdp"
FILES = sorted(DATA.glob("*.pomdpx")) if DATA.is_dir() else []
NO_DATA = pytest.mark.skip(reason=f"shared POMDPX data folder not found at {DATA}")
FILE_PARAMS = [pytest.param(f, id=f.name) for f in FILES] or [pytest.param(None, marks=NO_DATA)]


def data_file(folder: Path, name: str) -> Path:
    path = folder / name
    if not path.is_file():
        pytest.skip(f"{path} not found")
    return path


def model(
    variables: str,
    transitions: str,
    *,
    obs: str = "",
    rewards: str = "<Func><Var>rew</Var><Parent>null</Parent><Parameter/></Func>",
    start: str = "",
    gamma: str = "0.9",
) -> mdpkit.POMDP:
    """A POMDPX text from its pieces, parsed."""
    return parse_pomdpx(
        text(variables, transitions, obs=obs, rewards=rewards, start=start, gamma=gamma)
    )


def text(
    variables: str,
    transitions: str,
    *,
    obs: str = "",
    rewards: str = "<Func><Var>rew</Var><Parent>null</Parent><Parameter/></Func>",
    start: str = "",
    gamma: str = "0.9",
) -> str:
    parts = [
        '<?xml version="1.0"?>\n<pomdpx version="1.0">',
        f"<Discount>{gamma}</Discount>",
        f'<Variable>\n{variables}\n<RewardVar vname="rew"/>\n</Variable>',
    ]
    if start:
        parts.append(f"<InitialStateBelief>{start}</InitialStateBelief>")
    parts.append(f"<StateTransitionFunction>\n{transitions}\n</StateTransitionFunction>")
    if obs:
        parts.append(f"<ObsFunction>{obs}</ObsFunction>")
    parts.append(f"<RewardFunction>{rewards}</RewardFunction>\n</pomdpx>")
    return "\n".join(parts)


def cond(var: str, parents: str, *entries: tuple[str, str], tag: str = "CondProb") -> str:
    body = "".join(
        f"<Entry><Instance>{i}</Instance><ProbTable>{p}</ProbTable></Entry>" for i, p in entries
    )
    return f"<{tag}><Var>{var}</Var><Parent>{parents}</Parent><Parameter>{body}</Parameter></{tag}>"


def func(parents: str, *entries: tuple[str, str]) -> str:
    body = "".join(
        f"<Entry><Instance>{i}</Instance><ValueTable>{v}</ValueTable></Entry>" for i, v in entries
    )
    return f"<Func><Var>rew</Var><Parent>{parents}</Parent><Parameter>{body}</Parameter></Func>"


SV = '<StateVar vnamePrev="s0" vnameCurr="s1"><ValueEnum>l m r</ValueEnum></StateVar>'
AV = '<ActionVar vname="act"><ValueEnum>stay go</ValueEnum></ActionVar>'
XV = '<StateVar vnamePrev="x0" vnameCurr="x1" fullyObs="true"><NumValues>2</NumValues></StateVar>'
YV = '<StateVar vnamePrev="y0" vnameCurr="y1"><NumValues>2</NumValues></StateVar>'
STAY = cond("s1", "act s0", ("* - -", "identity"))


def error(body: str, **kw: str) -> str:
    with pytest.raises(ParseError) as info:
        parse_pomdpx(body, **kw)
    return str(info.value)


# ------------------------------------------------------------------------- real files
def test_the_shared_folder_has_the_three_examples():
    if not FILES:
        pytest.skip(f"shared POMDPX data folder not found at {DATA}")
    assert {f.name for f in FILES} >= {"Tiger.pomdpx", "Hallway.pomdpx", "RockSample_7_8.pomdpx"}


@pytest.mark.parametrize("path", FILE_PARAMS)
def test_every_real_file_reads(path):
    m = read_pomdpx(path)
    S, A = m.n_states, m.n_actions
    np.testing.assert_allclose(m.mdp.P.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(m.O.sum(axis=2), np.ones((S, A)), atol=1e-12)
    assert abs(m.start.sum() - 1) < 1e-12 and 0 < m.gamma < 1


def test_tiger_equals_the_cassandra_tiger():
    x = read_pomdpx(data_file(DATA, "Tiger.pomdpx"))
    c = read_pomdp(data_file(CASSANDRA, "tiger.95.POMDP"))
    np.testing.assert_array_equal(x.mdp.dense_P(), c.mdp.dense_P())
    np.testing.assert_array_equal(x.O, c.O)
    np.testing.assert_array_equal(x.mdp.r, c.mdp.r)
    np.testing.assert_array_equal(x.start, c.start)
    assert x.mdp.state_labels == c.mdp.state_labels == ("tiger-left", "tiger-right")
    assert x.mdp.action_labels == c.mdp.action_labels
    assert x.observation_labels == ("obs-left", "obs-right") and x.observed is None


def test_hallway_equals_the_cassandra_hallway():
    x = read_pomdpx(data_file(DATA, "Hallway.pomdpx"))
    c = read_pomdp(data_file(CASSANDRA, "hallway.POMDP"))
    np.testing.assert_allclose(x.mdp.dense_P(), c.mdp.dense_P(), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(x.O, c.O, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(x.mdp.r, c.mdp.r)
    np.testing.assert_allclose(x.start, c.start, rtol=1e-12)
    assert x.mdp.state_labels[:2] == ("s0", "s1")  # NumValues names


# ------------------------------------------------------------------------- the rules
def test_wildcards_identity_and_last_entry_wins():
    t = cond("s1", "act s0", ("* - -", "identity"), ("go * r", "1"), ("go * -", "0 0 1"))
    t = t.replace(
        "</Parameter>",
        "<Entry><Instance>go l l</Instance><ProbTable>1</ProbTable>"
        "</Entry><Entry><Instance>go l r</Instance><ProbTable>0</ProbTable></Entry>"
        "</Parameter>",
    )
    P = model(f"{SV}\n{AV}", t).mdp.dense_P()
    np.testing.assert_array_equal(P[:, 0], np.eye(3))
    np.testing.assert_array_equal(P[:, 1], [[1, 0, 0], [0, 0, 1], [0, 0, 1]])


def test_dash_numbers_run_row_major_over_the_dash_positions():
    t = cond("s1", "act s0", ("stay - -", "0.5 0.5 0 0 1 0 0.25 0.25 0.5"), ("go * -", "uniform"))
    P = model(f"{SV}\n{AV}", t).mdp.dense_P()
    np.testing.assert_array_equal(P[:, 0], [[0.5, 0.5, 0], [0, 1, 0], [0.25, 0.25, 0.5]])
    np.testing.assert_allclose(P[:, 1], 1 / 3, rtol=1e-15)


def test_indices_and_numvalues_names():
    v = '<StateVar vnamePrev="s0" vnameCurr="s1"><NumValues>3</NumValues></StateVar>'
    a = '<ActionVar vname="act"><NumValues>2</NumValues></ActionVar>'
    t = cond(
        "s1",
        "act s0",
        ("a0 - -", "identity"),
        ("1 s0 2", "1"),
        ("a1 1 -", "0 1 0"),
        ("a1 s2 s0", "1"),
    )
    m = model(f"{v}\n{a}", t)
    assert m.mdp.state_labels == ("s0", "s1", "s2") and m.mdp.action_labels == ("a0", "a1")
    np.testing.assert_array_equal(m.mdp.dense_P()[:, 1], [[0, 0, 1], [0, 1, 0], [1, 0, 0]])


def test_rows_off_by_less_than_the_tolerance_are_renormalised():
    t = cond("s1", "act s0", ("* * -", "0.333333 0.333333 0.333333"))
    P = model(f"{SV}\n{AV}", t).mdp.dense_P()
    np.testing.assert_allclose(P, 1 / 3, rtol=1e-15)


def test_fully_observed_variables_come_first_and_make_the_factor():
    rock = '<StateVar vnamePrev="k0" vnameCurr="k1"><ValueEnum>bad good</ValueEnum></StateVar>'
    pos = (
        '<StateVar vnamePrev="p0" vnameCurr="p1" fullyObs="true">'
        "<ValueEnum>a b c</ValueEnum></StateVar>"
    )
    t = cond("k1", "act k0", ("* - -", "identity")) + cond(
        "p1", "act p0", ("stay - -", "identity"), ("go * c", "1")
    )
    o = '<ObsVar vname="z"><ValueEnum>hi lo</ValueEnum></ObsVar>'
    obs = cond("z", "act k1 p1", ("* good * -", "0.9 0.1"), ("* bad * -", "0.2 0.8"))
    m = model(f"{rock}\n{pos}\n{AV}\n{o}", t, obs=obs)
    assert m.mdp.state_labels == ("a,bad", "a,good", "b,bad", "b,good", "c,bad", "c,good")
    np.testing.assert_array_equal(m.observed, [0, 0, 1, 1, 2, 2])
    np.testing.assert_array_equal(m.factor.y, [0, 1, 0, 1, 0, 1])
    np.testing.assert_allclose(m.O[:, 0, 0], [0.2, 0.9] * 3)
    P = m.mdp.dense_P()
    assert P[2 * 2 + 1, 1, 2 * 2 + 1] == 1.0  # (b, good) --go--> (c, good)


def test_next_state_conditioned_on_another_next_state():
    x, y = XV, YV
    t = cond("y1", "x1 y0", ("s0 - -", "identity"), ("s1 * -", "0.5 0.5")) + cond(
        "x1", "act x0", ("* * -", "0.25 0.75")
    )
    P = model(f"{x}\n{y}\n{AV}", t).mdp.dense_P()
    np.testing.assert_allclose(P[0, 0], [0.25, 0, 0.375, 0.375])
    np.testing.assert_allclose(P[1, 1], [0, 0.25, 0.375, 0.375])


def test_several_action_and_observation_variables_are_mixed_radix():
    a2 = '<ActionVar vname="b"><ValueEnum>u v w</ValueEnum></ActionVar>'
    o1 = '<ObsVar vname="z1"><ValueEnum>p q</ValueEnum></ObsVar>'
    o2 = '<ObsVar vname="z2"><ValueEnum>e f</ValueEnum></ObsVar>'
    t = cond("s1", "s0", ("- -", "identity"))
    obs = cond("z1", "act", ("stay -", "1 0"), ("go -", "0 1")) + cond(
        "z2", "b s1", ("* * -", "uniform"), ("w r -", "0 1")
    )
    m = model(f"{SV}\n{AV}\n{a2}\n{o1}\n{o2}", t, obs=obs)
    assert m.mdp.action_labels == ("stay,u", "stay,v", "stay,w", "go,u", "go,v", "go,w")
    assert m.observation_labels == ("p,e", "p,f", "q,e", "q,f")
    np.testing.assert_allclose(m.O[0, 4], [0, 0, 0.5, 0.5])
    np.testing.assert_allclose(m.O[2, 5], [0, 0, 0, 1])


def test_rewards_sum_over_funcs_and_next_state_rewards_are_expected():
    t = cond("s1", "act s0", ("stay - -", "identity"), ("go * -", "0.5 0.25 0.25"))
    o = '<ObsVar vname="z"><ValueEnum>hi lo</ValueEnum></ObsVar>'
    obs = cond("z", "act s1", ("* * -", "0.75 0.25"))
    rewards = (
        func("act s0", ("go *", "-1"), ("go l", "-2"))
        + func("s1", ("r", "4"))
        + func("act z", ("go hi", "8"))
    )
    m = model(f"{SV}\n{AV}\n{o}", t, obs=obs, rewards=rewards)
    np.testing.assert_allclose(m.mdp.r[:, 0], [0, 0, 4])
    np.testing.assert_allclose(m.mdp.r[:, 1], [-2 + 1 + 6, -1 + 1 + 6, -1 + 1 + 6])


def test_start_belief_is_the_product_and_uniform_when_absent():
    x, y = XV, YV
    t = cond("x1", "x0", ("- -", "identity")) + cond("y1", "y0", ("- -", "identity"))
    start = cond("x0", "null", ("-", "0.25 0.75")) + cond(
        "y0", "x0", ("s0 -", "1 0"), ("s1 -", "uniform")
    )
    np.testing.assert_allclose(
        model(f"{x}\n{y}\n{AV}", t, start=start).start, [0.25, 0, 0.375, 0.375]
    )
    np.testing.assert_array_equal(model(f"{x}\n{y}\n{AV}", t).start, 0.25)
    assert model(f"{x}\n{y}\n{AV}", t).n_observations == 1


def test_terminal_states_are_self_loops_with_zero_reward():
    t = cond("s1", "act s0", ("* - -", "identity"), ("go l m", "1"), ("go l l", "0"))
    m = model(f"{SV}\n{AV}", t, rewards=func("act s0", ("* m", "1")))
    np.testing.assert_array_equal(terminal_states(m), [2])
    np.testing.assert_array_equal(terminal_states(m.mdp), [2])
    with pytest.raises(ValidationError, match="model must be"):
        terminal_states("x")


# --------------------------------------------------------- the dense and sparse tables agree
_ENTRY = st.tuples(
    st.lists(st.sampled_from(["*", "-", "0", "1", "2"]), min_size=3, max_size=3),
    st.integers(0, 10**6),
)


@given(st.lists(_ENTRY, min_size=1, max_size=8))
@settings(max_examples=60, deadline=None)
def test_dense_and_sparse_tables_paint_the_same_cells(entries):
    rng = np.random.default_rng(len(entries))
    body = [("* - -", "1 0 0 0 1 0 0 0 1")]
    for inst, seed in entries:
        k = math.prod(3 if t == "-" else 1 for t in inst[1:]) * (2 if inst[0] == "-" else 1)
        inst[0] = {"0": "stay", "1": "go", "2": "*"}.get(inst[0], inst[0])
        vals = np.random.default_rng(seed).random(k) * (rng.random(k) < 0.7)
        body.append((" ".join(inst), " ".join(map(repr, vals.tolist()))))
    t = (
        cond("s1", "act s0", *body)
        .replace("<ProbTable>", "<ValueTable>")
        .replace("</ProbTable>", "</ValueTable>")
    )
    v = f"{SV}\n{AV}"
    rewards = t.replace("CondProb", "Func").replace("<Var>s1</Var>", "<Var>rew</Var>")
    rewards = rewards.replace("<Parent>act s0</Parent>", "<Parent>act s0 s1</Parent>")
    dense = model(v, STAY, rewards=rewards).mdp.r
    saved = pomdpx_module._DENSE_CELLS
    try:
        pomdpx_module._DENSE_CELLS = 0
        sparse = model(v, STAY, rewards=rewards).mdp.r
    finally:
        pomdpx_module._DENSE_CELLS = saved
    np.testing.assert_array_equal(dense, sparse)


# ------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("transitions", "match"),
    [
        (
            cond("s1", "act s0", ("* -", "identity")),
            r":\d+: <Instance> '\* -' has 2 values, expected 3",
        ),
        (
            cond("s1", "act s0", ("* * x", "1")),
            r"<Instance>: 'x' is not a value of s1 \(values: l, m, r\)",
        ),
        (cond("s1", "act s0", ("* * -", "0.5 0.5")), r"<ProbTable> has 2 numbers, expected 3"),
        (
            cond("s1", "act s0", ("* * -", "0.5 0.5 oops")),
            r"<ProbTable>: expected a number, got 'oops'",
        ),
        (
            cond("s1", "act s0", ("* * -", "1.5 0 0")),
            r"expected a probability in \[0, 1\], got '1.5'",
        ),
        (
            cond("s1", "act s0", ("* * -", "0.5 0 0")),
            r"<CondProb>: P\(s1 \| act=stay, s0=l\) sums to 0.5",
        ),
        (
            cond("s1", "act s0", ("stay - -", "identity")),
            r"P\(s1 \| act=go, s0=l\) sums to 0, expected 1",
        ),
        (cond("s1", "act s0", ("* * *", "identity")), r"'identity' needs exactly two '-'"),
        (cond("s1", "act s0", ("* * l", "uniform")), r"'uniform' needs '\*' or '-' for s1"),
        (cond("s1", "act zz", ("* * *", "1")), r"<Parent> 'zz' of s1: expected one of"),
        (
            cond("s0", "act s0", ("* * *", "1")),
            r"<Var> 's0' in <StateTransitionFunction> must be a vnameCurr",
        ),
        (cond("s1", "act s0", ("* * -", "1 0 0")) * 2, r"a second <CondProb> for s1"),
        ("", r"<StateTransitionFunction> has no <CondProb> for s1"),
        (
            STAY.replace("<Parameter>", '<Parameter type="DD">'),
            r'<Parameter type="DD"> is not supported',
        ),
        (STAY.replace("<Var>s1</Var>", ""), r"<Parameter> before <Var> and <Parent>"),
        (STAY.replace("<Entry>", "<Entry><Bogus/>"), r"unexpected element <Bogus> in <Entry>"),
        (STAY.replace("<ProbTable>identity</ProbTable>", ""), r"<Entry> has no <ProbTable>"),
    ],
)
def test_errors_name_the_element_and_line(transitions, match):
    msg = error(text(f"{SV}\n{AV}", transitions), filename="bad.pomdpx")
    assert re.match(r"bad\.pomdpx:\d+: ", msg), msg
    assert re.search(match, msg), msg


def test_error_lines_are_those_of_the_element():
    body = text(
        f"{SV}\n{AV}", cond("s1", "act s0", ("* * -", "0.5 0.5")).replace("<Entry>", "\n\n<Entry>")
    )
    line = next(i for i, t in enumerate(body.splitlines(), 1) if "<ProbTable>" in t)
    assert error(body).startswith(f"<string>:{line}: <ProbTable> has 2 numbers")


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ("<pomdpx><Discount>0.9", r"malformed XML"),
        ("<nope/>", r"expected the root element <pomdpx>, got <nope>"),
        (text(SV, STAY), r"<Variable> declares no <ActionVar>"),
        (text(f"{SV}\n{AV}", STAY, gamma="1.5"), r"<Discount> is 1.5, expected"),
        (text(f"{SV}\n{AV}", STAY).replace("<Discount>0.9</Discount>", ""), r"no <Discount>"),
        (text(f"{SV}\n{SV}\n{AV}", STAY), r"<Variable>: the name 's0' is declared twice"),
        (text(f"{SV}\n{AV}".replace("l m r", "l l r"), STAY), r"<ValueEnum> of s0 repeats 'l'"),
        (
            text(f"{SV}\n{AV}", STAY).replace("<Discount>", "<Foo/><Discount>"),
            r"unknown element <Foo>",
        ),
        (
            text(
                AV + '<StateVar vnamePrev="s0" vnameCurr="s1"><NumValues>99999999999</NumValues>'
                "</StateVar>",
                STAY,
            ),
            r"<NumValues> of s0: expected a count in 1 .. ",
        ),
        (
            text(
                f"{SV}\n{AV}"
                + "".join(
                    f'<StateVar vnamePrev="q{i}" vnameCurr="r{i}"><NumValues>10'
                    "</NumValues></StateVar>"
                    for i in range(8)
                ),
                STAY,
            ),
            r"more than MAX_ROWS",
        ),
    ],
)
def test_file_level_errors(body, match):
    assert re.search(match, error(body)), error(body)


def test_missing_file_is_a_parse_error(tmp_path):
    with pytest.raises(ParseError, match=r"nope\.pomdpx: cannot read the file"):
        read_pomdpx(tmp_path / "nope.pomdpx")


# ------------------------------------------------------------------- hostile XML
LAUGHS = (
    '<?xml version="1.0"?>\n<!DOCTYPE lolz [\n<!ENTITY lol "lol">\n'
    + "".join(
        f'<!ENTITY lol{i} "{("&lol" + (str(i - 1) if i > 1 else "") + ";") * 10}">\n'
        for i in range(1, 10)
    )
    + "]>\n<pomdpx><Description>&lol9;</Description></pomdpx>\n"
)
EXTERNAL = (
    '<?xml version="1.0"?>\n<!DOCTYPE pomdpx [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>\n'
    "<pomdpx><Description>&xxe;</Description></pomdpx>\n"
)
EXTERNAL_DTD = (
    '<?xml version="1.0"?>\n<!DOCTYPE pomdpx SYSTEM "http://127.0.0.1:9/x.dtd">\n<pomdpx/>'
)
PARAMETER = (
    '<?xml version="1.0"?>\n<!DOCTYPE pomdpx [<!ENTITY % p SYSTEM "file:///etc/passwd"> %p;]>\n'
    "<pomdpx/>"
)


@pytest.mark.parametrize(
    "body",
    [LAUGHS, EXTERNAL, EXTERNAL_DTD, PARAMETER],
    ids=["billion-laughs", "external-entity", "external-dtd", "parameter-entity"],
)
def test_entity_and_dtd_tricks_are_refused_at_once(body, tmp_path):
    path = tmp_path / "evil.pomdpx"
    path.write_text(body)
    t0 = time.perf_counter()
    with pytest.raises(ParseError, match=r"evil\.pomdpx:2: refused: DTDForbidden"):
        read_pomdpx(path)
    assert time.perf_counter() - t0 < 1.0


# ------------------------------------------------------------------------- fuzzing
_VOCAB = [
    "*",
    "-",
    "identity",
    "uniform",
    "0",
    "1",
    "0.5",
    "null",
    "s0",
    "s1",
    "<",
    ">",
    "&",
    "</Entry>",
    "<Entry>",
    "<Instance>",
    "</Instance>",
    "1e999",
    "nan",
    "-1",
    '"',
    "/>",
]
_MUTATION = st.tuples(
    st.sampled_from(["delete", "duplicate", "replace", "insert_char"]),
    st.integers(0, 10**6),
    st.sampled_from(_VOCAB),
    st.characters(codec="utf-8", exclude_categories=("Cs",)),
)


def _small_factored() -> str:
    rng = np.random.default_rng(3)
    P = rng.dirichlet(np.ones(4), size=(4, 2)) * (rng.random((4, 2, 4)) < 0.6) + np.eye(4)[:, None]
    P /= P.sum(axis=2, keepdims=True)
    O = rng.dirichlet(np.ones(2), size=(4, 2))
    m = mdpkit.MDP(P, rng.normal(size=(4, 2)), 0.9)
    return format_pomdpx(mdpkit.POMDP(m, O, observed=np.array([0, 0, 1, 1])))


_SOURCES = {"small-factored.pomdpx": _small_factored()}
for _f in FILES:
    if _f.stat().st_size < 5000:
        _SOURCES[_f.name] = _f.read_text(encoding="latin-1")


@given(st.sampled_from(sorted(_SOURCES)), st.lists(_MUTATION, min_size=1, max_size=4))
@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_mutated_files_give_a_model_or_an_mdpkit_error_naming_the_element(name, mutations):
    body = _SOURCES[name]
    for op, k, word, char in mutations:
        if op == "insert_char":
            pos = k % (len(body) + 1)
            body = body[:pos] + char + body[pos:]
            continue
        parts = re.split(r"(\s+|(?=<)|(?<=>))", body)
        i = k % len(parts)
        if op == "delete":
            parts[i] = ""
        elif op == "duplicate":
            parts[i] = parts[i] + " " + parts[i]
        else:
            parts[i] = word
        body = "".join(p for p in parts if p is not None)
    try:
        m = parse_pomdpx(body, filename=name)
    except MDPKitError as exc:
        msg = str(exc)
        assert msg.startswith(name + ":"), msg
        assert "<" in msg or "malformed XML" in msg, msg
    else:
        assert isinstance(m, mdpkit.POMDP)


# ------------------------------------------------------------------------ round trip
def assert_same(a: mdpkit.POMDP, b: mdpkit.POMDP) -> None:
    assert a.gamma == b.gamma
    assert abs(a.mdp.P - b.mdp.P).max() <= 1e-12
    np.testing.assert_allclose(b.mdp.r, a.mdp.r, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(b.O, a.O, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(b.start, a.start, rtol=1e-12, atol=1e-15)


@st.composite
def factored_models(draw):
    X, Y = draw(st.integers(1, 3)), draw(st.integers(1, 3))
    A, Z = draw(st.integers(1, 3)), draw(st.integers(1, 3))
    rect = draw(st.booleans())
    seed = draw(st.integers(0, 2**31))
    rng = np.random.default_rng(seed)
    counts = np.full(X, Y) if rect else rng.integers(1, Y + 1, size=X)
    S = int(counts.sum())
    observed = np.repeat(np.arange(X), counts)
    rng.shuffle(observed)
    P = rng.random((S, A, S)) * (rng.random((S, A, S)) < 0.5) + 1e-3 * np.eye(S)[:, None]
    P /= P.sum(axis=2, keepdims=True)
    O = rng.random((S, A, Z)) * (rng.random((S, A, Z)) < 0.6) + 1e-3
    O /= O.sum(axis=2, keepdims=True)
    r = rng.normal(size=(S, A)) * (rng.random((S, A)) < 0.7)
    b0 = rng.random(S) * (rng.random(S) < 0.7) + 1e-3
    mdp = mdpkit.MDP(P, r, draw(st.sampled_from([0.5, 0.95])))
    flat = draw(st.booleans())
    return mdpkit.POMDP(mdp, O, start=b0 / b0.sum(), observed=None if flat else observed)


@given(factored_models())
@settings(max_examples=40, deadline=None)
def test_round_trip_gives_the_same_arrays(m):
    back = parse_pomdpx(format_pomdpx(m))
    if m.factor is None:
        assert_same(m, back)
        assert back.mdp.state_labels == m.mdp.state_labels
        assert back.observation_labels == m.observation_labels
        return
    f = m.factor
    assert back.n_states == f.n_x * f.n_y
    np.testing.assert_array_equal(back.observed, np.arange(back.n_states) // f.n_y)
    # the model's states sit at cell x * Y + y; the others are unreachable padding
    cell = f.x * f.n_y + f.y
    P = back.mdp.P[(cell[:, None] * m.n_actions + np.arange(m.n_actions)).ravel()][:, cell]
    assert abs(P - m.mdp.P).max() <= 1e-12
    np.testing.assert_allclose(back.mdp.r[cell], m.mdp.r, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(back.O[cell], m.O, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(back.start[cell], m.start, rtol=1e-12, atol=1e-15)
    pads = np.setdiff1d(np.arange(back.n_states), cell)
    assert set(terminal_states(back).tolist()) >= set(pads.tolist())
    assert back.start[pads].sum() == 0


def test_round_trip_of_an_mdp_is_fully_observed(tmp_path):
    mdp = mdpkit.worlds.lab("stochastic")
    back = read_pomdpx(write_pomdpx(mdp, tmp_path / "lab.pomdpx"))
    assert abs(back.mdp.P - mdp.P).max() <= 1e-12 and back.n_observations == 1
    np.testing.assert_array_equal(back.observed, np.arange(mdp.n_states))
    np.testing.assert_allclose(back.mdp.r, mdp.r, rtol=1e-12)


@pytest.mark.parametrize("path", FILE_PARAMS)
def test_round_trip_of_every_small_real_file(path, tmp_path):
    if path.stat().st_size > 120_000:
        pytest.skip("large file: the written flat tables take long to read back")
    m = read_pomdpx(path)
    assert_same(m, read_pomdpx(write_pomdpx(m, tmp_path / path.name)))


def test_writer_refuses_other_objects(tmp_path):
    with pytest.raises(ValidationError, match="model must be an mdpkit.POMDP or MDP"):
        write_pomdpx("model", tmp_path / "x.pomdpx")
    assert not (tmp_path / "x.pomdpx").exists()


# ------------------------------------------------------- RockSample[7, 8]: file and world
def test_rocksample_7_8_file_against_worlds_rocksample():
    """The file's model and ``worlds.rocksample(7, 8)`` differ exactly where stated below.

    States match by ``(x, y, rocks)``: the file's robot value ``s{x}{y}`` is its fully
    observed ``x`` (index ``7 x + y``), its rocks the hidden ``y`` with rock 0 most significant
    and ``good = 1``; mdpkit's state is ``(x + 7 y) 2^8 + m`` with bit ``i`` of ``m`` for
    rock ``i``. Actions: ``amn ame ams amw ac0..ac7 as`` against ``North South East West
    Sample Check0..7``. Then:

    - the file's exit is the robot value ``st``: 256 terminal states (one per rock state)
      where mdpkit has one exit state; ``East`` from the last column reaches it with +10 in both;
    - the file's wall moves (``North`` at ``y = 6``, ``South`` at ``y = 0``, ``West`` at
      ``x = 0``) and ``Sample`` on a cell without a rock go to ``st`` with -100, where mdpkit
      stays in place with 0 (walls) or -10 (sampling nothing);
    - the file has two observations, and every action but a check observes ``ogood`` with
      probability 1, where mdpkit observes ``none``: both uninformative;
    - checks agree to the file's 6 digits; every other transition and reward is identical.

    The differing actions are dominated in both models (a check stays in place for 0), so
    the optimal values agree: with the same ``max_backups`` the brackets overlap.
    """
    F = read_pomdpx(data_file(DATA, "RockSample_7_8.pomdpx"))
    W = mdpkit.worlds.rocksample(7, 8)
    n, k, M = 7, 8, 256
    cells = np.arange(n * n)
    bits = (np.arange(M)[:, None] >> np.arange(k)) & 1
    y_file = (bits << (k - 1 - np.arange(k))).sum(axis=1)
    phi = ((cells % n * n + cells // n)[:, None] * M + y_file[None, :]).ravel()
    act = np.array([0, 2, 1, 3, 12, *range(4, 4 + k)])
    assert F.n_states == 50 * M and W.n_states == n * n * M + 1
    assert [F.mdp.action_labels[a] for a in act[:5]] == ["amn", "ams", "ame", "amw", "as"]
    assert F.mdp.state_labels[phi[3 * M + 0b101]] == "s30,good,bad,good,bad,bad,bad,bad,bad"
    np.testing.assert_array_equal(F.observed, np.arange(F.n_states) // M)

    exit_w, A = W.n_states - 1, W.n_actions
    rows_w = np.arange(exit_w * A)
    rows_f = (phi[:, None] * F.n_actions + act[None, :]).ravel()
    assert (np.diff(W.mdp.P.indptr)[rows_w] == 1).all()  # both deterministic
    assert (np.diff(F.mdp.P.indptr)[rows_f] == 1).all()
    next_w = W.mdp.P.indices[W.mdp.P.indptr[rows_w]]
    next_f = F.mdp.P.indices[F.mdp.P.indptr[rows_f]]
    r_w, r_f = W.mdp.r[:exit_w].ravel(), F.mdp.r[phi][:, act].ravel()
    terminal_f = terminal_states(F)
    np.testing.assert_array_equal(terminal_f, np.arange(49 * M, 50 * M))  # robot value st
    np.testing.assert_array_equal(terminal_states(W), [exit_w])
    to_st = np.isin(next_f, terminal_f)
    exits = next_w == exit_w
    same = ~to_st & ~exits
    np.testing.assert_array_equal(phi[next_w[same]], next_f[same])
    np.testing.assert_array_equal(r_w[same], r_f[same])
    assert to_st[exits].all() and (r_w[exits] == 10).all() and (r_f[exits] == 10).all()
    differ = to_st & ~exits
    s_w, a_w = np.divmod(rows_w[differ], A)
    cell = s_w // M
    wall = ((a_w == 0) & (cell // n == n - 1)) | ((a_w == 1) & (cell // n == 0))
    wall |= (a_w == 3) & (cell % n == 0)
    rocks = {x + n * y for x, y in ROCK_LAYOUTS[(7, 8)]}
    nothing = (a_w == 4) & ~np.isin(cell, list(rocks))
    assert (wall ^ nothing).all() and differ.sum() == (21 + 41) * M
    assert (r_f[differ] == -100).all() and (next_w[differ] == s_w).all()
    np.testing.assert_array_equal(r_w[differ], np.where(nothing, -10.0, 0.0))

    O_w, O_f = W.O[:exit_w], F.O[phi]
    np.testing.assert_allclose(O_f[:, act[5:], :], O_w[:, 5:, :2], atol=1e-6)
    assert (O_w[:, :5, 2] == 1).all() and (O_f[:, act[:5], 0] == 1).all()
    np.testing.assert_array_equal(F.start[phi], W.start[:exit_w])

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mdpkit.ConvergenceWarning)
        sf = mdpkit.solve_pomdp(F, max_backups=100, max_seconds=60)
        sw = mdpkit.solve_pomdp(W, max_backups=100, max_seconds=60)
    assert sf.value <= sw.upper + 1e-9 and sw.value <= sf.upper + 1e-9
