"""Metrics shared by every experiment and test: plain functions over sampled signals (numpy arrays).

Signals are sampled at a fixed step; lengths are in samples unless a step ``dt`` (s) is given.
"""
from __future__ import annotations

import numpy as np


def per_period(error: np.ndarray, samples_per_period: int) -> tuple[np.ndarray, np.ndarray]:
    """RMS and maximum absolute value of ``error`` in each complete period.

    Returns two arrays of shape (number of complete periods,), in the unit of ``error``.
    """
    if samples_per_period < 1:
        raise ValueError(f"samples_per_period = {samples_per_period} must be >= 1")
    periods = len(error) // samples_per_period
    blocks = np.asarray(error[: periods * samples_per_period]).reshape(periods, samples_per_period)
    return np.sqrt(np.mean(blocks**2, axis=1)), np.max(np.abs(blocks), axis=1)


def periodic_lag(reference: np.ndarray, output: np.ndarray, dt: float) -> float:
    """Delay (s) of ``output`` behind ``reference`` over one period of both.

    Both arrays hold exactly one period of a periodic steady state; the lag is the circular
    shift that maximises their cross-correlation (a positive value: the output is late).
    """
    if len(reference) != len(output) or len(reference) < 2:
        raise ValueError("reference and output must be one period each, of equal length >= 2")
    r = reference - np.mean(reference)
    y = output - np.mean(output)
    correlation = np.fft.irfft(np.conj(np.fft.rfft(r)) * np.fft.rfft(y), n=len(r))
    shift = int(np.argmax(correlation))
    if shift > len(r) // 2:
        shift -= len(r)
    return shift * dt


def peak_abs(signal: np.ndarray) -> float:
    """Largest absolute value of a signal."""
    return float(np.max(np.abs(signal)))
