r"""Signal processing of a log, stated and reproducible: filter, differentiate, decimate, trim.

The same zero-phase low-pass filter is applied to :math:`q`, :math:`\dot q` and :math:`\tau`
(a Butterworth filter of order :math:`n` and cut-off :math:`f_c`, run forwards and backwards
by :func:`scipy.signal.sosfiltfilt`: no delay, magnitude :math:`|H(f)|^2 = 1/(1 + (f/f_c)^{2n})`),
so the filter distorts the measured torque and the regressor built from the filtered motion
alike (Gautier's parallel filtering). :math:`\dot q` is differentiated from the filtered
:math:`q` when it is not logged, and :math:`\ddot q` always from the filtered :math:`\dot q`,
by fourth-order central differences

.. math:: \dot x_k \approx \frac{x_{k-2} - 8x_{k-1} + 8x_{k+1} - x_{k+2}}{12\,\Delta t}

(error :math:`(\omega\Delta t)^4/30` relative at angular frequency :math:`\omega`; second-order
one-sided at the two first and last samples, which the edge trimming drops anyway). Then the
filter's edge samples are dropped (the transient of the forward-backward pass:
:attr:`Processing.edge` samples at each end, default three time constants
:math:`3 f_s / f_c`), and one sample in :attr:`Processing.decimate` is kept. The filter is the
anti-aliasing filter of the decimation, so the cut-off must lie below the decimated Nyquist
frequency.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from adaptrack.identify.log import Log, LogError

__all__ = ["Processed", "Processing", "differentiate", "process"]


@dataclass(frozen=True)
class Processing:
    """The processing options, each with a default, all recorded in identification.json.

    Attributes:
        cutoff: Cut-off frequency [Hz] of the low-pass filter; ``0``: no filtering.
        order: Order of the Butterworth filter (the forward-backward pass doubles it).
        decimate: Keep one sample in this many after filtering (``1``: all).
        edge: Samples dropped at each end; ``None``: ``ceil(3 fs / cutoff)`` (4 unfiltered: the
            one-sided differences of dq and of ddq).
    """

    cutoff: float = 20.0
    order: int = 4
    decimate: int = 1
    edge: int | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.cutoff) and self.cutoff >= 0):
            raise LogError(f"--cutoff {self.cutoff}: a frequency in Hz >= 0 (0: no filter)")
        if not (1 <= int(self.order) <= 12) or int(self.order) != self.order:
            raise LogError(f"--order {self.order}: an integer from 1 to 12")
        if int(self.decimate) != self.decimate or self.decimate < 1:
            raise LogError(f"--decimate {self.decimate}: an integer >= 1")
        if self.edge is not None and (int(self.edge) != self.edge or self.edge < 0):
            raise LogError(f"edge {self.edge}: an integer number of samples >= 0")

    def edge_samples(self, rate: float) -> int:
        """Samples dropped at each end for a log sampled at ``rate`` [Hz]."""
        if self.edge is not None:
            return int(self.edge)
        if self.cutoff == 0:
            return 4  # the one-sided differences at the ends of dq (when differentiated) and of ddq
        return max(4, int(math.ceil(3.0 * rate / self.cutoff - 1e-6)))  # (a rate read off timestamps rounds)

    def as_dict(self, rate: float | None = None) -> dict:
        """The options as recorded (with the edge samples resolved at ``rate``)."""
        out: dict[str, object] = {
            "cutoff_hz": self.cutoff,
            "order": int(self.order),
            "filter": "butterworth, zero-phase (sosfiltfilt)" if self.cutoff else "none",
            "decimate": int(self.decimate),
            "differentiation": "4th-order central differences (ddq from the filtered dq; dq from q if not logged)",
        }
        out["edge_samples"] = self.edge_samples(rate) if rate is not None else self.edge
        return out


@dataclass
class Processed:
    """A processed log: the samples the regressor is evaluated at.

    Attributes:
        time: Shape (N,) [s].
        q, dq, ddq: Shape (N, nv).
        tau: Filtered torque, shape (N, nv).
        rate: Sampling rate after decimation [Hz].
        log: The log it came from.
    """

    time: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray
    rate: float
    log: Log


def differentiate(x: np.ndarray, dt: float) -> np.ndarray:
    """Fourth-order central differences along axis 0 (second-order at the ends), same shape."""
    x = np.asarray(x, dtype=float)
    out = np.empty_like(x)
    n = x.shape[0]
    if n < 5:
        return np.gradient(x, dt, axis=0, edge_order=1 if n < 3 else 2)
    out[2:-2] = (x[:-4] - 8.0 * x[1:-3] + 8.0 * x[3:-1] - x[4:]) / (12.0 * dt)
    ends = np.gradient(x[:3], dt, axis=0, edge_order=2), np.gradient(x[-3:], dt, axis=0, edge_order=2)
    out[:2] = ends[0][:2]
    out[-2:] = ends[1][-2:]
    return out


def process(log: Log, options: Processing) -> Processed:
    """Filter, differentiate, trim and decimate one log.

    Raises:
        LogError: A cut-off at or above the Nyquist frequency (or above the decimated one), or
            too few samples left after the edges are dropped.
    """
    rate = log.rate
    dt = 1.0 / rate
    nyquist = 0.5 * rate
    if options.cutoff >= nyquist:
        raise LogError(
            f"{log.path}: --cutoff {options.cutoff:g} Hz must be below the Nyquist frequency "
            f"{nyquist:g} Hz of the log (sampled at {rate:g} Hz)"
        )
    if options.cutoff and options.decimate > 1 and options.cutoff >= nyquist / options.decimate:
        raise LogError(
            f"{log.path}: --decimate {options.decimate} keeps {rate / options.decimate:g} Hz, whose Nyquist frequency "
            f"{nyquist / options.decimate:g} Hz is below the cut-off {options.cutoff:g} Hz (aliasing); lower one"
        )
    edge = options.edge_samples(rate)
    if log.time.size <= 2 * edge + 5:
        raise LogError(
            f"{log.path}: {log.time.size} samples, but {edge} are dropped at each end "
            f"(3 time constants of the {options.cutoff:g} Hz filter); log longer or raise --cutoff"
        )
    if options.cutoff:
        from scipy.signal import butter, sosfiltfilt

        sos = butter(int(options.order), options.cutoff, btype="low", fs=rate, output="sos")

        def smooth(x):
            return sosfiltfilt(sos, x, axis=0)
    else:

        def smooth(x):
            return x

    q = smooth(log.q)
    tau = smooth(log.tau)
    dq = smooth(log.dq) if log.dq is not None else differentiate(q, dt)
    ddq = differentiate(dq, dt)
    keep = slice(edge, log.time.size - edge, int(options.decimate))
    return Processed(log.time[keep], q[keep], dq[keep], ddq[keep], tau[keep], rate / options.decimate, log)
