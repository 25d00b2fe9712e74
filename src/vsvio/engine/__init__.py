"""Streaming engines: how :class:`~vsvio.inference.StreamingVIO` computes one frame gap.

=============  =====================================================================
engine         what runs
=============  =====================================================================
``reference``  ``VIO.step`` on the live model, fp32: the numerics of training
               validation and ``vsvio evaluate`` (the default)
``fast``       the optimised inference copy (:mod:`vsvio.engine.fast`): fp32 or bf16,
               CPU (oneDNN/AMX) or CUDA (CUDA graphs)
``onnx``       the exported graphs through onnxruntime (:mod:`vsvio.engine.onnx`)
=============  =====================================================================

Every engine decides before the encoder and runs it only for chosen frames.
"""

from __future__ import annotations

import torch

from vsvio.engine.base import DTYPES, DecideFirstEngine, StepEngine, torch_dtype
from vsvio.errors import ModelError

#: Engine names and what they are (the same keys drive validation and ``--help``).
ENGINES: dict[str, str] = {
    "reference": "VIO.step, fp32, as vsvio evaluate runs it",
    "fast": "the optimised inference copy (fp32 or bf16)",
    "onnx": "the exported ONNX graphs through onnxruntime",
}


#: ``--backend`` choices of ``vsvio run`` / ``vsvio bench``.
BACKENDS: tuple[str, ...] = ("torch", "onnx")


def stream_engine(backend: str, dtype: str) -> str:
    """The engine ``vsvio run`` uses for a ``--backend`` and ``--dtype``.

    ``torch`` fp32 is the reference step (the numbers of ``vsvio evaluate``), ``torch`` bf16
    the fast step, ``onnx`` (fp32) onnxruntime.

    Raises:
        ModelError: an unknown backend or dtype, or onnx with bf16.
    """
    torch_dtype(dtype)
    if backend == "torch":
        return "reference" if dtype == "fp32" else "fast"
    if backend == "onnx":
        if dtype != "fp32":
            raise ModelError(f"the onnx backend runs fp32 only, not {dtype}")
        return "onnx"
    raise ModelError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")


def build_engine(
    model,
    engine: str = "reference",
    dtype: str = "fp32",
    device: torch.device | str = "cpu",
    threads: int | None = None,
) -> StepEngine:
    """The engine named ``engine`` for ``model``.

    Args:
        model: a :class:`~vsvio.model.vio.VIO`.
        engine: a key of :data:`ENGINES`.
        dtype: ``fp32`` or ``bf16`` (bf16: the fast engine only).
        device: where it runs.
        threads: intra-op threads of the onnx engine (``None``: torch's).

    Raises:
        ModelError: an unknown engine or dtype, or a combination that does not exist.
    """
    torch_dtype(dtype)
    if engine == "reference":
        from vsvio.engine.reference import ReferenceEngine

        return ReferenceEngine(model, dtype=dtype, device=device)
    if engine == "fast":
        from vsvio.engine.fast import FastEngine

        return FastEngine(model, dtype=dtype, device=device)
    if engine == "onnx":
        if dtype != "fp32":
            raise ModelError(f"the onnx engine runs fp32 only, not {dtype}")
        from vsvio.engine.onnx import OnnxEngine

        return OnnxEngine.from_model(model, device=device, threads=threads)
    raise ModelError(f"unknown engine {engine!r}; choose one of {', '.join(ENGINES)}")


__all__ = [
    "BACKENDS",
    "DTYPES",
    "ENGINES",
    "DecideFirstEngine",
    "StepEngine",
    "build_engine",
    "stream_engine",
    "torch_dtype",
]
