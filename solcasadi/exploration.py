"""Exploration signals added to the control while the model forms.

With W = 0 the SOL control is exactly zero, so the input coefficients W_j are
never excited unless something else moves u: a seeded multisine does that.
"""

from __future__ import annotations

import numpy as np

from .exceptions import ParameterError

__all__ = ["Multisine"]


class Multisine:
    """A seeded sum of sines, peak at most ``amplitude``, active for ``duration`` seconds.

    Parameters
    ----------
    m : int
        Number of inputs (each gets its own frequencies and phases).
    amplitude : float or array_like, shape (m,)
        Peak amplitude per input; 0 disables exploration.
    duration : float
        Seconds from the controller's first step during which it is on (``inf``: always).
    seed : int or sequence of int
        Seed of the random frequencies and phases (anything ``numpy.random.default_rng`` takes).
    n_sines : int
        Number of sines per input.
    f_min, f_max : float
        Frequency band in Hz.
    """

    def __init__(self, m: int, amplitude=0.0, duration: float = 0.0, seed: int = 0,
                 n_sines: int = 5, f_min: float = 0.2, f_max: float = 5.0):
        amp = np.broadcast_to(np.asarray(amplitude, dtype=float), (m,)).copy()
        if np.any(~np.isfinite(amp)) or np.any(amp < 0):
            raise ParameterError(f"exploration amplitude must be finite and >= 0, got {amplitude!r}")
        if np.isnan(duration) or duration < 0:
            raise ParameterError(f"exploration duration must be >= 0 (inf: always on), got {duration!r}")
        if not 0 < f_min <= f_max:
            raise ParameterError(f"need 0 < f_min <= f_max, got {f_min}, {f_max}")
        rng = np.random.default_rng(seed)
        self.amplitude, self.duration = amp, float(duration)
        self.freqs = rng.uniform(f_min, f_max, size=(m, n_sines))
        self.phases = rng.uniform(0, 2 * np.pi, size=(m, n_sines))

    def __call__(self, t: float) -> np.ndarray:
        """The exploration input at time t (zero after ``duration``)."""
        if t >= self.duration or not self.amplitude.any():
            return np.zeros(len(self.amplitude))
        # the mean as np.mean computes it (sum, then divide): the same bits, without its overhead
        s = np.add.reduce(np.sin(2 * np.pi * self.freqs * t + self.phases), axis=1) / self.freqs.shape[1]
        return self.amplitude * s
