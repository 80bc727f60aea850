"""A plain NumPy right-hand side of the Lagrangian model: the baseline "a user would write".

Used only by the benchmark (and checked against the compiled kernel in
``tests/test_benchmarks.py`` so the comparison is honest). Printed mode formula (2.33),
``np.linalg.solve`` for the mass matrix, Python-level motion and gains.
"""

from __future__ import annotations

import numpy as np


class NumpyModel:
    def __init__(self, m, omega_p, omega_q, k, motion, kp_kq=None, kdp=0.0, kdq=0.0):
        self.m, self.wp2, self.wq2 = m, omega_p**2, omega_q**2
        self.k = np.asarray(k, float)
        self.sigma = (np.cos(self.k) + np.cosh(self.k)) / (np.sin(self.k) + np.sinh(self.k))
        self.motion = motion  # callable t -> (s, s', s'')
        self.gains = kp_kq or (lambda t: (0.0, 0.0))
        self.kdp, self.kdq = kdp, kdq
        self.n = self.k.size

    def modes(self, x):
        k, sg = self.k, self.sigma
        y = k * x
        phi = np.cosh(y) - np.cos(y) - sg * (np.sinh(y) - np.sin(y))
        dphi = k * (np.sinh(y) + np.sin(y) - sg * (np.cosh(y) - np.cos(y)))
        ddphi = k**2 * (np.cosh(y) + np.cos(y) - sg * (np.sinh(y) + np.sin(y)))
        return phi, dphi, ddphi

    def __call__(self, t, y):
        n, m = self.n, self.m
        s, sd, sdd = self.motion(t)
        kp, kq = self.gains(t)
        phi, dphi, ddphi = self.modes(s)
        p, q, al = y[0], y[1], y[2 : n + 2]
        pd, qd, ald = y[n + 2], y[n + 3], y[n + 4 :]
        th, vt, a1, c2 = dphi @ al, phi @ ald, dphi @ ald, ddphi @ al
        M = np.zeros((n + 2, n + 2))
        M[0, 0] = M[1, 1] = m
        M[0, 2:] = M[2:, 0] = m * th * phi
        M[1, 2:] = M[2:, 1] = m * phi
        M[2:, 2:] = np.eye(n) + m * np.outer(phi, phi)
        f = np.empty(n + 2)
        f[0] = -m * (sdd + sd * a1 * th + vt * (sd * c2 + a1) + (self.wp2 - kp) * p + self.kdp * pd)
        f[1] = -m * (sd * a1 + (self.wq2 - kq) * q + self.kdq * qd)
        f[2:] = (
            -(self.k**4) * al
            - m * phi * (sdd * th + sd * (sd + pd) * c2 + (2 * sd + pd) * a1)
            - m * dphi * (sd * (sd + pd) * th - pd * vt + sd * qd)
        )
        acc = np.linalg.solve(M, f)
        return np.concatenate([y[n + 2 :], acc])
