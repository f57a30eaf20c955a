"""The learners' results follow the result protocol (src/mdpkit/learning/result.py)."""

from __future__ import annotations

import numpy as np
import pytest

from mdpkit import (
    ConvergenceWarning,
    Estimate,
    Progress,
    Result,
    q_learning,
    rtdp,
    td0,
    td_lambda,
    worlds,
)
from mdpkit.learning import sample_transitions

M = worlds.lab("stochastic")
POL = np.zeros(16, dtype=int)
LEARNERS = {
    "td0": lambda **kw: td0(M, POL, **kw),
    "td_lambda": lambda **kw: td_lambda(M, POL, lam=0.5, **kw),
    "q_learning": lambda **kw: q_learning(M, **kw),
    "rtdp": lambda **kw: rtdp(M, **kw),
}


@pytest.mark.parametrize("name", sorted(LEARNERS))
def test_every_estimate_follows_the_protocol_and_is_read_only(name):
    est = LEARNERS[name](n_steps=1000, rng=0)
    assert isinstance(est, Estimate) and isinstance(est, Result)
    assert est.method == est.algorithm == name
    assert est.converged is True and est.iterations == est.n_steps == 1000
    assert est.message == "processed all 1000 samples" and est.seconds > 0
    arrays = [est.V, est.visits, est.history.steps, est.history.estimates]
    arrays += [a for a in (est.Q, est.policy, est.r, est.history.p_row_error) if a is not None]
    if est.P is not None:
        arrays += [est.P.data, est.P.indices, est.P.indptr]
    for arr in arrays:
        assert not arr.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            arr[...] = 0
    with pytest.raises(AttributeError):
        est.algorithm = "other"


def test_transitions_are_read_only():
    tr = sample_transitions(M, n_steps=10, rng=0)
    assert not any(a.flags.writeable for a in (tr.x, tr.a, tr.y, tr.reward, tr.restart))


@pytest.mark.parametrize("name", sorted(LEARNERS))
def test_a_callback_stop_is_visible(name):
    """Returning True stops the run after the block.

    The result has converged=False, one warning, and a history holding only the
    checkpoints reached (with their true values).
    """
    seen: list[Progress] = []

    def stop_after_first_block(info: Progress) -> bool:
        seen.append(info)
        return True

    with pytest.warns(ConvergenceWarning, match=f"{name}: stopped by the callback after 65536"):
        est = LEARNERS[name](n_steps=200_000, rng=3, callback=stop_after_first_block)
    assert len(seen) == 1 and seen[0].iteration == 65536 and seen[0].total == 200_000
    assert est.converged is False and est.n_steps == est.iterations == 65536
    assert est.history.steps[-1] <= 65536 and len(est.history) == len(est.history.estimates)
    full = LEARNERS[name](n_steps=65536, rng=3)
    np.testing.assert_array_equal(est.V, full.V)
    k = len(est.history)
    np.testing.assert_array_equal(
        est.history.estimates[-1],
        LEARNERS[name](n_steps=int(est.history.steps[k - 1]), rng=3).history.estimates[-1],
    )


def test_a_callback_returning_something_else_than_true_does_not_stop():
    est = q_learning(M, n_steps=70_000, rng=0, callback=lambda info: 1)
    assert est.converged and est.n_steps == 70_000
