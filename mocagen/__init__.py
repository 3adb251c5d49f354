"""mocagen: build MOCA-style synthetic IUV datasets of posed human bodies.

Importing this package pulls in no GL, no torch and no ufbx; each pipeline
stage imports its heavy dependencies only when it is used.
"""

import os as _os
import platform as _platform
import sys as _sys

__version__ = "0.1.0"

# The same dataset on every CPU. numpy's and scipy's OpenBLAS pick their float kernels by
# CPU at load time (with or without FMA, 128- to 512-bit vectors), and the rounding of the
# small matrix products and 3 x 3 SVDs of retargeting and camera sampling differs between
# those kernels: pose and camera arrays then differ in their low bits. Every mocagen process
# therefore asks OpenBLAS for the one kernel set that every x86-64 CPU runs (its SSE3
# "Prescott" kernels; the builder's matrices are 3 x 3 and 4 x 4, so speed does not suffer).
# It takes effect where numpy is not loaded yet: the CLI and every worker process it starts
# (they inherit the environment). MOCAGEN_BLAS_CORETYPE=native keeps the CPU's own kernels.
BLAS_CORETYPE = _os.environ.get("MOCAGEN_BLAS_CORETYPE", "Prescott")
if BLAS_CORETYPE != "native" and _platform.machine().lower() in ("x86_64", "amd64") and "numpy" not in _sys.modules:
    _os.environ["OPENBLAS_CORETYPE"] = BLAS_CORETYPE

from mocagen.errors import (  # noqa: E402
    InputFileError,
    MocagenError,
    RecipeError,
    RenderError,
    ShardError,
    TemplateError,
)

__all__ = [
    "__version__",
    "MocagenError",
    "InputFileError",
    "RecipeError",
    "RenderError",
    "ShardError",
    "TemplateError",
]
