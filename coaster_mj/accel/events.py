"""Sign events of one acceleration signal: zero crossings, running duration, sustained events.

Thesis §2.7: "when the direction of the acceleration changes from positive to negative or
vice versa, the duration is reset to zero" and §2.7.3: an event is *sustained* when it lasts
at least 0.2 s from zero crossing to zero crossing; shorter impacts are outside the norm.

Conventions (documented interpretation):

- A sample with a >= 0 belongs to a positive event, a < 0 to a negative one (the sign test
  of AdmissibleX/Y/Z.m, thesis App. I.3-I.5).
- The zero crossing between two samples of different sign is interpolated linearly; an event
  lasts from its opening crossing to its closing one. The first event opens at the first
  sample, the last one closes at the last sample (the record boundaries).
- The running duration of a sample is its time since the opening crossing of its event.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Events:
    """Sign events of a signal (``m`` events over ``n`` samples), all arrays numpy."""

    start: np.ndarray       # (m,) first sample index of each event
    stop: np.ndarray        # (m,) one past the last sample index
    t_open: np.ndarray      # (m,) opening zero-crossing time [s]
    t_close: np.ndarray     # (m,) closing zero-crossing time [s]
    sign: np.ndarray        # (m,) +1 or -1
    peak: np.ndarray        # (m,) first sample index of the largest |a| in the event
    peak_last: np.ndarray   # (m,) last sample index of the largest |a| (≠ peak on a plateau)
    is_peak: np.ndarray     # (n,) bool: the sample equals its event's largest |a|
    sustained: np.ndarray   # (m,) bool, duration >= min_sustained_s
    event_of: np.ndarray    # (n,) event index of every sample
    running: np.ndarray     # (n,) running duration of every sample [s]

    @property
    def duration(self) -> np.ndarray:
        return self.t_close - self.t_open


# Durations equal to the sustained threshold count as sustained ("at least 0.2 s"); this
# slack only absorbs floating-point rounding of the interpolated crossing times.
_TIME_SLACK = 1e-9


def sign_events(t: np.ndarray, a: np.ndarray, min_sustained_s: float) -> Events:
    """Split ``a`` (sampled at increasing times ``t``) into sign events (vectorised)."""
    t = np.asarray(t, dtype=float)
    a = np.asarray(a, dtype=float)
    n = a.size
    pos = a >= 0.0
    change = np.flatnonzero(pos[1:] != pos[:-1]) + 1        # first sample of each new event
    start = np.r_[0, change]
    stop = np.r_[change, n]
    # Linear zero crossing between samples i-1 and i (their difference is never 0: one
    # is >= 0, the other < 0).
    a0, a1 = a[change - 1], a[change]
    t_cross = t[change - 1] + (t[change] - t[change - 1]) * a0 / (a0 - a1)
    t_open = np.r_[t[0], t_cross]
    t_close = np.r_[t_cross, t[-1]]
    event_of = np.repeat(np.arange(start.size), stop - start)
    running = t - t_open[event_of]
    sign = np.where(pos[start], 1, -1)
    sustained = (t_close - t_open) >= min_sustained_s - _TIME_SLACK
    absa = np.abs(a)
    is_peak = absa == np.maximum.reduceat(absa, start)[event_of]
    idx = np.flatnonzero(is_peak)
    seg = event_of[idx]
    first = idx[np.r_[True, seg[1:] != seg[:-1]]]     # every event holds at least one peak
    last = idx[np.r_[seg[1:] != seg[:-1], True]]
    return Events(start=start, stop=stop, t_open=t_open, t_close=t_close, sign=sign,
                  peak=first, peak_last=last, is_peak=is_peak, sustained=sustained,
                  event_of=event_of, running=running)


def segment_argmax(x: np.ndarray, start: np.ndarray, event_of: np.ndarray) -> np.ndarray:
    """Index of the first maximum of ``x`` within each segment ``start[k]:start[k+1]``."""
    idx = np.flatnonzero(x == np.maximum.reduceat(x, start)[event_of])
    seg = event_of[idx]
    return idx[np.r_[True, seg[1:] != seg[:-1]]]
