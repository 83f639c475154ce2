"""Timing helper shared by the benchmarks: median and p99 of repeated calls, in microseconds."""

from __future__ import annotations

import time

import numpy as np


def time_us(fn, repeat: int = 2000, warmup: int = 100) -> dict:
    """Median, p99 and min [µs] of ``repeat`` timed calls of ``fn`` after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    samples = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter_ns()
        fn()
        samples[i] = (time.perf_counter_ns() - t0) / 1e3
    return {
        "median_us": round(float(np.median(samples)), 2),
        "p99_us": round(float(np.percentile(samples, 99)), 2),
        "min_us": round(float(samples.min()), 2),
        "repeat": repeat,
    }
