"""SARSOP .policy files: SARSOP's own policies evaluate to its bounds; mdpkit's load back."""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mdpkit
from mdpkit.errors import ParseError, ValidationError
from mdpkit.io import read_policy, read_pomdp, read_pomdpx, write_policy
from mdpkit.model import Factor
from mdpkit.pomdp import AlphaVectorPolicy

REPO = Path(__file__).resolve().parents[2]
SHARED = next(
    (p for p in (REPO.parent / "shared", REPO.parent.parent / "shared") if p.is_dir()),
    REPO.parent / "shared",
)
DATA = SHARED / "data" / "pomdpx"
CASSANDRA = SHARED / "data" / "pomdp"


def data_file(folder: Path, name: str) -> Path:
    path = folder / name
    if not path.is_file():
        pytest.skip(f"{path} not found")
    return path


# ---------------------------------------------------------------- SARSOP's own policies
def test_sarsop_tiger_policy_value_at_b0_is_its_lower_bound():
    # written by pomdpsol on ../pomdp/tiger.95.POMDP (SOURCES.md): that file's state and
    # action order (listen, open-left, open-right), the same as Tiger.pomdpx's
    tiger = read_pomdp(data_file(CASSANDRA, "tiger.95.POMDP"))
    pol = read_policy(data_file(DATA, "tiger.95.sarsop.policy"), model=tiger)
    assert pol.alphas.shape == (5, 2) and pol.factor is None
    assert pol.value(tiger.start) == pytest.approx(19.3711, abs=5e-5)
    assert pol.action(tiger.start) == 0  # listen
    assert pol.action(np.array([0.02, 0.98])) == 1  # open-left: the tiger is on the right
    same = read_policy(data_file(DATA, "tiger.95.sarsop.policy"))  # no model: flat
    np.testing.assert_array_equal(same.alphas, pol.alphas)
    x = read_pomdpx(data_file(DATA, "Tiger.pomdpx"))
    assert same.value(x.start) == pytest.approx(19.3711, abs=5e-5)


def test_sarsop_tiger_bound_is_below_the_optimum_mdpkit_certifies():
    tiger = read_pomdp(data_file(CASSANDRA, "tiger.95.POMDP"))
    pol = read_policy(data_file(DATA, "tiger.95.sarsop.policy"))
    sol = mdpkit.solve_pomdp(tiger, rtol=1e-7)
    assert pol.value(tiger.start) <= sol.upper + 1e-9
    assert sol.value - 1e-3 <= pol.value(tiger.start)


def test_sarsop_hallway_policy_value_at_start_is_its_lower_bound():
    hallway = read_pomdp(data_file(CASSANDRA, "hallway.POMDP"))
    pol = read_policy(data_file(DATA, "hallway.sarsop.policy"), model=hallway)
    assert pol.alphas.shape == (249, 60)
    assert pol.value(hallway.start) == pytest.approx(0.98715, abs=5e-6)
    assert 0 <= pol.action(hallway.start) < hallway.n_actions


# ---------------------------------------------------------------- mdpkit's policies
def test_solution_written_loads_back_identical(tmp_path):
    tiger = read_pomdp(data_file(CASSANDRA, "tiger.95.POMDP"))
    sol = mdpkit.solve_pomdp(tiger, rtol=1e-6)
    back = read_policy(write_policy(sol, tmp_path / "t.policy", model_name="tiger.95.POMDP"))
    np.testing.assert_array_equal(back.alphas, sol.alphas)
    np.testing.assert_array_equal(back.actions, sol.actions)
    assert back.value(tiger.start) == sol.rule.value(tiger.start) == sol.value
    text = (tmp_path / "t.policy").read_text()
    assert 'model="tiger.95.POMDP"' in text and 'numObsValue="1"' in text


_FLOATS = st.floats(allow_nan=False, allow_infinity=False, width=64)


@given(
    st.integers(1, 3),
    st.integers(1, 4),
    st.integers(1, 5),
    st.booleans(),
    st.lists(_FLOATS, min_size=60, max_size=60),
    st.integers(0, 2**31),
)
@settings(max_examples=60, deadline=None)
def test_written_vectors_read_back_bit_for_bit(X, Y, K, factored, pool, seed):
    import tempfile

    rng = np.random.default_rng(seed)
    n = Y if factored else X * Y
    alphas = np.resize(np.array(pool), K * n).reshape(K, n)
    actions = rng.integers(0, 4, size=K)
    if factored:
        factor = Factor.of(np.arange(X * Y) // Y)
        pol = AlphaVectorPolicy(alphas, actions, rng.integers(0, X, size=K), factor)
    else:
        pol = AlphaVectorPolicy(alphas, actions)
    with tempfile.TemporaryDirectory() as d:
        back = read_policy(write_policy(pol, Path(d) / "p.policy"))
    np.testing.assert_array_equal(back.alphas, pol.alphas)
    np.testing.assert_array_equal(back.actions, pol.actions)
    if factored and X > 1:
        np.testing.assert_array_equal(back.observed, pol.observed)
        np.testing.assert_array_equal(back.factor.x, factor.x)
    else:
        assert back.factor is None or X == 1


def test_factored_policy_value_reads_the_observed_value_from_the_support(tmp_path):
    factor = Factor.of(np.array([0, 0, 1, 1]))
    pol = AlphaVectorPolicy(
        np.array([[1.0, 0.0], [0.0, 2.0], [5.0, 5.0]]),
        np.array([0, 1, 2]),
        np.array([0, 0, 1]),
        factor,
    )
    back = read_policy(write_policy(pol, tmp_path / "f.policy"))
    assert back.value(np.array([0.5, 0.5, 0, 0])) == 1.0
    assert back.action(np.array([0.5, 0.5, 0, 0])) == 1
    assert back.value(np.array([0, 0, 0.3, 0.7])) == 5.0
    x = re.findall(r'obsValue="(\d)"', (tmp_path / "f.policy").read_text())
    assert x == ["0", "0", "1"]


def test_model_gives_the_factor(tmp_path):
    P = np.ones((4, 1, 4)) / 4
    m = mdpkit.POMDP(
        mdpkit.MDP(P, np.zeros((4, 1)), 0.9), np.ones((4, 1, 1)), observed=np.array([1, 0, 1, 0])
    )
    pol = AlphaVectorPolicy(
        np.array([[1.0, 2.0], [3.0, 4.0]]), np.array([0, 0]), np.array([0, 1]), m.factor
    )
    back = read_policy(write_policy(pol, tmp_path / "m.policy"), model=m)
    assert back.factor is m.factor
    assert back.value(np.array([0, 0, 1.0, 0])) == 4.0  # state 2 is (x=1, y=1)
    flat = AlphaVectorPolicy(np.arange(8.0).reshape(2, 4), np.array([0, 0]))
    back = read_policy(write_policy(flat, tmp_path / "flat.policy"), model=m)
    assert back.factor is None and back.value(np.array([0, 0, 1.0, 0])) == 6.0
    with pytest.raises(ParseError, match=r"do not fit the model"):
        read_policy(tmp_path / "m.policy", model=read_pomdp(data_file(CASSANDRA, "tiger.95.POMDP")))


def test_sparse_vectors_are_read(tmp_path):
    path = tmp_path / "s.policy"
    path.write_text(
        '<?xml version="1.0"?><Policy version="0.1" type="value">'
        '<AlphaVector vectorLength="3" numObsValue="1" numVectors="1">'
        '<SparseVector action="2" obsValue="0"><Entry>1 4.5</Entry><Entry>2 -1</Entry>'
        "</SparseVector></AlphaVector></Policy>"
    )
    pol = read_policy(path)
    np.testing.assert_array_equal(pol.alphas, [[0.0, 4.5, -1.0]])
    assert pol.actions.tolist() == [2]


def test_write_refuses_what_has_no_vectors(tmp_path):
    with pytest.raises(ValidationError, match="needs an AlphaVectorPolicy"):
        write_policy(mdpkit.mls_policy(mdpkit.worlds.lab_pomdp()), tmp_path / "x.policy")


HEAD = '<?xml version="1.0"?>\n<Policy version="0.1" type="value">\n'


@pytest.mark.parametrize(
    ("body", "match"),
    [
        (
            '<AlphaVector numObsValue="1" numVectors="1">',
            r":3: <AlphaVector> needs the attribute vectorLength",
        ),
        (
            '<AlphaVector vectorLength="2" numObsValue="1" numVectors="1">\n'
            '<Vector action="0" obsValue="0">1 2 3</Vector>',
            r":4: <Vector> has 3 numbers, expected vectorLength=2",
        ),
        (
            '<AlphaVector vectorLength="2" numObsValue="1" numVectors="1">\n'
            '<Vector action="0" obsValue="1">1 2</Vector>',
            r":4: <Vector> obsValue=1, expected < numObsValue=1",
        ),
        (
            '<AlphaVector vectorLength="2" numObsValue="1" numVectors="1">\n'
            '<Vector obsValue="0">1 2</Vector>',
            r":4: <Vector> needs the attribute action",
        ),
        (
            '<AlphaVector vectorLength="2" numObsValue="1" numVectors="2">\n'
            '<Vector action="0" obsValue="0">1 2</Vector>',
            r":3: numVectors=2, but the file has 1",
        ),
        (
            '<AlphaVector vectorLength="2" numObsValue="1" numVectors="1">\n'
            '<Vector action="0" obsValue="0">1 x</Vector>',
            r":4: <Vector>: expected numbers",
        ),
        ("<Bogus/>", r":3: unexpected element <Bogus> in <Policy>"),
    ],
)
def test_errors_name_the_element_and_line(body, match, tmp_path):
    path = tmp_path / "bad.policy"
    path.write_text(
        HEAD + body + "\n</AlphaVector></Policy>\n"
        if "AlphaVector" in body
        else HEAD + body + "\n</Policy>\n"
    )
    with pytest.raises(ParseError) as info:
        read_policy(path)
    assert str(info.value).startswith(str(path) + ":")
    assert re.search(match, str(info.value)), str(info.value)


def test_entity_tricks_are_refused_at_once(tmp_path):
    path = tmp_path / "evil.policy"
    laughs = "".join(f'<!ENTITY a{i} "{("&a" + str(i - 1) + ";") * 10}">' for i in range(1, 10))
    path.write_text(
        f'<?xml version="1.0"?>\n<!DOCTYPE Policy [<!ENTITY a0 "x">{laughs}]>\n'
        "<Policy>&a9;</Policy>"
    )
    t0 = time.perf_counter()
    with pytest.raises(ParseError, match=r"evil\.policy:2: refused: DTDForbidden"):
        read_policy(path)
    assert time.perf_counter() - t0 < 1.0
