r"""Step-size schedules :math:`\alpha_n` for the stochastic-approximation learners.

One family covers the usual choices:

.. math:: \alpha(n) = c \left(\frac{1 + n_0}{n + n_0}\right)^{\omega}, \qquad n = 1, 2, \dots

with scale :math:`c = \alpha(1) \in (0, 1]`, exponent :math:`\omega \in [0, 1]` and offset
:math:`n_0 \ge 0`. ``n`` counts visits (including the current one) to the current state
(``by="state"``), to the current state-action pair (``by="pair"``) or all samples so far
(``by="global"``). A schedule tuned for one counter does not suit another: counted
globally, a pair's step shrinks with every sample, about ``S*A`` times faster than with its
own visits (multiply the offset by ``S*A`` to compensate).

- :func:`constant`: :math:`\omega = 0`, :math:`\alpha = c` (tracks, never converges exactly);
- :func:`harmonic`: :math:`\alpha = 1/n`, the sample mean of eq. 6;
- :func:`polynomial`: :math:`\alpha \sim n^{-\omega}`, convergent for :math:`1/2 < \omega \le 1`;
- :func:`rescaled_linear`: :math:`\alpha = 1 / (1 + (1-\gamma)(n-1))`, i.e. :math:`\omega = 1`,
  :math:`n_0 = \gamma/(1-\gamma)`. The plain :math:`1/n` rule makes the error of a state that
  feeds back on itself decay only like :math:`n^{-(1-\gamma)}` (about :math:`n^{-0.05}` at
  :math:`\gamma = 0.95`); the rescaled rule restores a :math:`1/n` decay (Wainwright 2019,
  "Stochastic approximation with cone-contractive operators"). It is the default of
  :func:`~mdpkit.learning.td0`, :func:`~mdpkit.learning.td_lambda` and
  :func:`~mdpkit.learning.q_learning`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mdpkit._typing import ArrayLike, FloatArray
from mdpkit._validate import choice, nonnegative, probability, real
from mdpkit.errors import ValidationError

__all__ = ["StepSize", "constant", "harmonic", "polynomial", "rescaled_linear", "COUNTERS"]

#: What ``n`` counts: all samples, visits to the current state, visits to the current pair.
COUNTERS: tuple[str, ...] = ("global", "state", "pair")


@dataclass(frozen=True)
class StepSize:
    r"""The schedule :math:`\alpha(n) = c\,((1 + n_0)/(n + n_0))^{\omega}`.

    Attributes
    ----------
    scale : float
        :math:`c = \alpha(1)`, in ``(0, 1]``.
    omega : float
        Decay exponent :math:`\omega` in ``[0, 1]`` (0: constant step).
    offset : float
        :math:`n_0 \ge 0`; delays the decay without changing its rate.
    by : str
        ``"global"``, ``"state"`` or ``"pair"``: what the visit count ``n`` counts.
    """

    scale: float = 1.0
    omega: float = 1.0
    offset: float = 0.0
    by: str = "pair"

    def __post_init__(self) -> None:
        """Check the fields (or make the arrays read-only) once, at construction."""
        scale = real(self.scale, "step size scale", low=0.0, high=1.0, low_open=True)
        object.__setattr__(self, "scale", scale)
        object.__setattr__(self, "omega", probability(self.omega, "step size omega"))
        object.__setattr__(self, "offset", nonnegative(self.offset, "step size offset"))
        choice(self.by, "step size by", COUNTERS)

    def __call__(self, n: ArrayLike) -> FloatArray:
        r"""Return :math:`\alpha(n)` for visit counts ``n >= 1`` (array in, array out)."""
        counts = np.asarray(n, dtype=np.float64)
        if np.any(counts < 1):
            raise ValidationError("step size is defined for visit counts n >= 1")
        return self.scale * ((1.0 + self.offset) / (counts + self.offset)) ** self.omega

    def with_counter(self, by: str) -> StepSize:
        """Return the same schedule counting ``by`` instead."""
        return StepSize(self.scale, self.omega, self.offset, by)


def constant(alpha: float, *, by: str = "global") -> StepSize:
    """Return the constant step ``alpha`` in ``(0, 1]``."""
    return StepSize(scale=alpha, omega=0.0, offset=0.0, by=by)


def harmonic(*, by: str = "pair") -> StepSize:
    r"""Return :math:`\alpha = 1/n`: the running sample mean (eq. 6)."""
    return StepSize(scale=1.0, omega=1.0, offset=0.0, by=by)


def polynomial(
    omega: float, *, scale: float = 1.0, offset: float = 0.0, by: str = "pair"
) -> StepSize:
    r"""Return :math:`\alpha = c\,((1 + n_0)/(n + n_0))^{\omega}`.

    It converges for ``1/2 < omega <= 1``.
    """
    return StepSize(scale=scale, omega=omega, offset=offset, by=by)


def rescaled_linear(gamma: float, *, by: str = "pair") -> StepSize:
    r"""Return :math:`\alpha = 1 / (1 + (1 - \gamma)(n - 1))`, the default for ``gamma``."""
    g = real(gamma, "gamma", low=0.0, high=1.0, high_open=True)
    return StepSize(scale=1.0, omega=1.0, offset=g / (1.0 - g), by=by)
