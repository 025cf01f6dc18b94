"""Sigma points of the error state: filterpy's Van der Merwe weights, generated in place.

The weights, ``lambda`` and the ordering are filterpy's ``MerweScaledSigmaPoints`` (so the
filter is filterpy's scaled unscented transform). The points themselves are generated here
into a preallocated array with LAPACK's Cholesky factor (``dpotrf`` called directly, 1.6 µs
against 7 µs through ``numpy.linalg``): filterpy's ``sigma_points`` loops in Python over the
dimensions and costs ~45 µs for 15 dimensions, a third of the 1 kHz budget.
Around the zero mean of the error state the result is the same array (tested):
``chi_0 = 0, chi_{1..n} = +gamma L[:, k], chi_{n+1..2n} = -gamma L[:, k]`` with
``P = L L^T`` and ``gamma = sqrt(n + lambda)``.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints
from scipy.linalg import lapack


class NotPositiveDefinite(ArithmeticError):
    """The covariance lost positive definiteness (the filter must be re-initialised)."""


class SigmaPoints:
    def __init__(self, n: int, alpha: float, beta: float, kappa: float):
        self.points = MerweScaledSigmaPoints(n, alpha=alpha, beta=beta, kappa=kappa)
        self.n = n
        self.n_sigma = self.points.num_sigmas()
        lam = alpha**2 * (n + kappa) - n
        if n + lam <= 0.0:
            raise ValueError(f"sigma points: n + lambda = {n + lam:g} must be positive")
        self.gamma = math.sqrt(n + lam)
        self.Wm = np.array(self.points.Wm)
        self.Wc = np.array(self.points.Wc)
        self.Wm.flags.writeable = False
        self.Wc.flags.writeable = False
        self.L = np.zeros((n, n))  # Cholesky factor of the last call
        self.chi = np.zeros((self.n_sigma, n))  # error sigma points of the last call
        self._plus, self._minus = self.chi[1 : n + 1], self.chi[n + 1 :]

    def factor(self, P: np.ndarray) -> np.ndarray:
        """The lower Cholesky factor ``L`` of ``P`` (kept as ``self.L``), for a consumer that
        forms ``+/- gamma L e_k`` itself (``chi`` is not updated)."""
        L, info = lapack.dpotrf(P, lower=1, clean=1)
        if info != 0:
            raise NotPositiveDefinite(f"covariance is not positive definite (dpotrf {info})")
        self.L = L
        return L

    def generate(self, P: np.ndarray) -> np.ndarray:
        """Error sigma points (2n+1, n) of ``N(0, P)`` into ``self.chi``; also keeps ``L``."""
        L, info = lapack.dpotrf(P, lower=1, clean=1)
        if info != 0:
            raise NotPositiveDefinite(f"covariance is not positive definite (dpotrf {info})")
        # LAPACK's factor is in Fortran order: its transpose is contiguous, as the rows are
        np.multiply(L.T, self.gamma, self._plus)
        np.negative(self._plus, self._minus)
        self.L = L
        return self.chi
