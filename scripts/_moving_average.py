"""Shared by the benchmarks: the pull-off of a trajectory sampled by another integrator.

The benchmarks compare integrators that return samples (scipy's ``solve_ivp``, CyRK) with the
kernel, which computes the pull-off on the fly; this turns samples into the same quantity.
"""
from __future__ import annotations

import numpy as np

from vibrosweep import physics


def spring_force_average_peak(grid, x_integral, period, ppp, k, rate, spring_top0,
                              unloading_start):
    """Max of the one-period moving average of F̃_k = k̃ (x̃ − x̃_k) + 4/3 [-].

    grid : uniform times t̃ with ``ppp`` points per period
    x_integral : ∫ x̃ dt̃ at ``grid`` (any constant of integration)
    period, k, rate, spring_top0, unloading_start : T̃, k̃, r̃, x̃_k0, t̃_u [-]

    The spring top moves as x̃_k0 + r̃ (t̃ − t̃_u)⁺, whose window mean is exact; the largest
    window mean is refined by the parabola through it and its two neighbours.
    """
    def ramp(t):  # ∫ max(t − t̃_u, 0) dt
        return 0.5 * np.maximum(t - unloading_start, 0.0) ** 2

    xk_mean = spring_top0 + rate * (ramp(grid[ppp:]) - ramp(grid[:-ppp])) / period
    m = k * ((x_integral[ppp:] - x_integral[:-ppp]) / period - xk_mean) \
        + physics.ZERO_INDENTATION_FORCE
    j = int(np.argmax(m))
    if 0 < j < len(m) - 1:
        den = m[j + 1] - 2 * m[j] + m[j - 1]
        if den < 0:
            return m[j] - (m[j + 1] - m[j - 1]) ** 2 / (8 * den)
    return m[j]
