"""vsvio: efficient deep visual-inertial odometry with adaptive visual modality selection.

The heavy parts (torch models, the streaming API) are imported lazily on first attribute
access, so ``import vsvio`` and ``vsvio --help`` stay fast.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from vsvio.errors import VSVIOError

__version__ = "0.1.0"

# public name -> module that defines it; resolved on first access (PEP 562)
_LAZY = {
    "build_model": "vsvio.model",
    "StreamingVIO": "vsvio.inference",
    "StepResult": "vsvio.inference",
}

__all__ = ["VSVIOError", "__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'vsvio' has no attribute {name!r}")
