"""How the benchmarks report a number over many runs: median / p90 / worst, never a best run."""

from __future__ import annotations

import numpy as np


def spread(values, fmt: str = ".3f", absolute: bool = False, higher_better: bool = False) -> str:  # noqa: ANN001
    """'median / p90 / worst' of `values` ('-' for none); `absolute` for signed errors; `higher_better`
    for scores such as recall, whose 90th-percentile case and worst are the low ones (p10, minimum)."""
    if len(values) == 0:
        return "-"
    a = np.asarray(values, dtype=float)
    a = np.abs(a) if absolute else a
    if higher_better:
        return f"{np.median(a):{fmt}} / {np.percentile(a, 10):{fmt}} / {a.min():{fmt}}"
    return f"{np.median(a):{fmt}} / {np.percentile(a, 90):{fmt}} / {a.max():{fmt}}"


def readme_block(readme, name: str, text: str) -> None:  # noqa: ANN001 - a Path
    """Put `text` between the README's `<!-- name -->` and `<!-- /name -->` (appended if absent)."""
    start, end = f"<!-- {name} -->", f"<!-- /{name} -->"
    s = readme.read_text()
    block = f"{start}\n{text}\n{end}"
    s = s[:s.index(start)] + block + s[s.index(end) + len(end):] if start in s else s + "\n" + block + "\n"
    readme.write_text(s)
