"""Smooth low-discrepancy noise for the planner: Halton points on spline knots (STORM).

STORM's ``KnotSampleLib`` draws Gaussian Halton points for a few knots per joint and smooths
them with a quadratic B-spline over the horizon; the library is drawn once and reused at every
step, only the mean moves. Here the spline is an interpolating quadratic spline through knots
spread evenly over the step indices; because it is linear in the knot values it is applied as
one constant ``(num_knots, H)`` matrix to all samples at once, instead of STORM's Python loop of
``splrep`` calls per sample and joint.
"""

import numpy as np
from scipy.interpolate import make_interp_spline
from scipy.special import ndtri
from scipy.stats import qmc
import torch


def interpolation_matrix(num_knots, horizon, degree=2, times=None):
    """Matrix ``W`` with ``values (.., H) = knots (.., num_knots) @ W``.

    The knots sit evenly spaced over the step indices ``0 .. H-1``, or over the step times
    when ``times`` is given (on STORM's non-uniform grid that makes the noise as smooth in
    time early in the horizon as late in it); each column of ``W`` is then
    scaled so that unit-variance independent knots give unit-variance values at every step
    (between knots an interpolant averages its neighbours and would otherwise shrink the noise).

    :param num_knots: number of knots (>= 2)
    :param horizon: number of steps ``H``
    :param degree: spline degree (capped at ``num_knots - 1``)
    :param times: ``(H,)`` increasing time of each step, or None for step indices
    :returns: ``(num_knots, H)`` numpy float64 array
    """
    if num_knots < 2:
        raise ValueError('need at least 2 knots')
    t = np.arange(horizon, dtype=float) if times is None else np.asarray(times, dtype=float)
    x = np.linspace(t[0], t[-1], num_knots)
    k = int(min(degree, num_knots - 1))
    # The spline is linear in its data: interpolating the identity gives the basis.
    basis = make_interp_spline(x, np.eye(num_knots), k=k)(t)
    w = basis.T  # (num_knots, H)
    return w / np.sqrt((w * w).sum(0, keepdims=True))


def halton_gaussian(num_points, dims, seed=0):
    """Scrambled Halton points mapped to standard normals through the inverse CDF.

    :param num_points: number of points
    :param dims: dimension of each point
    :param seed: scrambling seed (the sequence is deterministic for a seed)
    :returns: ``(num_points, dims)`` numpy float64 array
    """
    u = qmc.Halton(d=dims, scramble=True, seed=seed).random(num_points)
    # Keep the tails finite: a point at exactly 0 would map to -inf.
    return ndtri(np.clip(u, 1e-6, 1.0 - 1e-6))


class KnotNoise:
    """A fixed library of smooth unit-variance noise sequences, joint-major ``(A, n, H)``.

    ``banks`` libraries are drawn at construction from one Halton sequence and handed out in
    turn by :meth:`next` (``banks = 1`` is STORM's fixed library). Drawing happens once: the
    hot path only reads a stored tensor.

    :param num_samples: sequences per bank ``n``
    :param horizon: steps ``H``
    :param dims: action dimension ``A``
    :param num_knots: spline knots per sequence
    :param seed: Halton scrambling seed
    :param banks: number of libraries to cycle through
    :param scales: std multipliers; the samples are split into equal groups, one per scale,
        so one library explores coarsely and refines finely at once
    :param degree: spline degree
    :param times: ``(H,)`` step times to spread the knots over, or None for step indices
    :param dtype: torch dtype
    :param device: torch device
    """

    def __init__(self, num_samples, horizon, dims, num_knots, seed=0, banks=1, scales=(1.0,),
                 degree=2, times=None, dtype=torch.float32, device='cpu'):
        self.num_samples = int(num_samples)
        self.horizon = int(horizon)
        self.dims = int(dims)
        self.banks = max(1, int(banks))
        w = interpolation_matrix(num_knots, horizon, degree, times)
        z = halton_gaussian(self.banks * self.num_samples, self.dims * num_knots, seed)
        z = z.reshape(self.banks, self.num_samples, self.dims, num_knots).transpose(0, 2, 1, 3)
        values = z @ w  # (banks, A, n, H)
        groups = np.array_split(np.arange(self.num_samples), len(scales))
        factor = np.ones(self.num_samples)
        for g, scale in zip(groups, scales):
            factor[g] = float(scale)
        values *= factor[None, None, :, None]
        self.library = torch.as_tensor(np.ascontiguousarray(values), dtype=dtype,
                                       device=device)
        self.index = 0

    def next(self):
        """Return the next bank, ``(A, n, H)`` (a stored tensor: do not modify)."""
        out = self.library[self.index]
        self.index = (self.index + 1) % self.banks
        return out

    def reset(self):
        """Start again from the first bank."""
        self.index = 0
