"""mocagen: build MOCA-style synthetic IUV datasets of posed human bodies.

Importing this package pulls in no GL, no torch and no ufbx; each pipeline
stage imports its heavy dependencies only when it is used.
"""

__version__ = "0.1.0"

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
