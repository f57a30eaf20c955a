"""Step-size schedules (src/mdpkit/learning/schedules.py)."""

from __future__ import annotations

import numpy as np
import pytest

from mdpkit.learning import StepSize, constant, harmonic, polynomial, rescaled_linear


def test_the_family_and_its_named_members():
    n = np.arange(1, 1001)
    np.testing.assert_allclose(harmonic()(n), 1.0 / n)
    np.testing.assert_allclose(constant(0.3)(n), 0.3)
    np.testing.assert_allclose(polynomial(0.7)(n), n**-0.7)
    np.testing.assert_allclose(
        polynomial(0.6, scale=0.5, offset=4.0)(n), 0.5 * (5 / (n + 4)) ** 0.6
    )
    np.testing.assert_allclose(rescaled_linear(0.95)(n), 1.0 / (1.0 + 0.05 * (n - 1)))


def test_every_schedule_starts_at_its_scale_and_never_increases():
    for s in (harmonic(), constant(0.2), polynomial(0.8, offset=10), rescaled_linear(0.9)):
        a = s(np.arange(1, 10_000))
        assert a[0] == pytest.approx(s.scale)
        assert np.all(np.diff(a) <= 0) and np.all(a > 0)


def test_counters_and_immutability():
    s = polynomial(0.7, by="state")
    assert s.by == "state" and s.with_counter("global").by == "global"
    assert s.with_counter("global").omega == 0.7
    with pytest.raises(AttributeError):
        s.omega = 0.5  # type: ignore[misc]
    assert StepSize() == harmonic()


def test_counts_below_one_are_refused():
    with pytest.raises(ValueError, match="visit counts n >= 1"):
        harmonic()(0)
