"""Which kernels the matcher runs: numba (compiled) or the pure-numpy fallback, which gives the same answers.

The fallback is for platforms where numba has no wheel yet (a new Python, an unusual CPU); select
it with NAVGIS_KERNELS=numpy or MatcherSettings(backend="numpy"). numba is also left for numpy
when it cannot be imported.
"""

from __future__ import annotations

import os
from types import ModuleType

DEFAULT = os.environ.get("NAVGIS_KERNELS", "numba")


def kernels(name: str = DEFAULT) -> ModuleType:
    if name not in ("numba", "numpy"):
        raise ValueError(f"kernel backend {name!r}: expected 'numba' or 'numpy'")
    if name == "numba":
        try:
            from . import kernels as compiled
        except ImportError:  # numba missing or broken for this interpreter
            name = "numpy"
        else:
            return compiled
    from . import kernels_numpy

    return kernels_numpy
