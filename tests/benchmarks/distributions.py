"""How the benchmarks report a number over many runs: median / p90 / worst, never a best run."""

from __future__ import annotations

import numpy as np


def spread(values, fmt: str = ".3f", absolute: bool = False) -> str:  # noqa: ANN001
    """'median / p90 / worst' of `values` ('-' for none); `absolute` for signed errors."""
    if len(values) == 0:
        return "-"
    a = np.asarray(values, dtype=float)
    a = np.abs(a) if absolute else a
    return f"{np.median(a):{fmt}} / {np.percentile(a, 90):{fmt}} / {a.max():{fmt}}"
