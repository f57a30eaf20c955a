"""Exceptions and warnings raised by mdpkit."""

from __future__ import annotations

__all__ = ["MDPKitError", "ValidationError", "ParseError", "SolverError", "ConvergenceWarning"]


class MDPKitError(ValueError):
    """Base class of every error mdpkit raises on bad input or a failed computation.

    The message names the offending field and index, e.g.
    ``P[3, 2, :] sums to 0.85, expected 1 (tolerance 1e-09)``.
    """


class ValidationError(MDPKitError, TypeError):
    """A model, policy or parameter does not satisfy its contract.

    Both a ``ValueError`` (through :class:`MDPKitError`) and a ``TypeError``, so that code
    catching either for a wrong value or a wrong type sees it (as scikit-learn's
    ``InvalidParameterError``).
    """


class ParseError(MDPKitError):
    """A model file could not be read.

    The message starts with ``path:line:column:`` for a bad token, ``path:line:`` for an entry
    found wrong at the end of the file, and ``path:`` for a file-level problem.
    """


class SolverError(MDPKitError):
    """An external solver (e.g. HiGHS through ``scipy.optimize.linprog``) failed."""


class ConvergenceWarning(UserWarning):
    """An iterative method stopped at ``max_iter`` before meeting its tolerance."""
