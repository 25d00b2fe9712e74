"""Streaming engines: how :class:`~vsvio.inference.StreamingVIO` computes one frame gap.

=============  =====================================================================
engine         what runs
=============  =====================================================================
``reference``  ``VIO.step`` on the live model, fp32: the numerics of training
               validation and ``vsvio evaluate`` (the default)
``fast``       the optimised inference copy (:mod:`vsvio.engine.fast`): fp32 or bf16,
               CPU (oneDNN/AMX) or CUDA (CUDA graphs)
``onnx``       the exported graphs through onnxruntime (:mod:`vsvio.engine.onnx`): fp32,
               or int8 with a quantised encoder (:mod:`vsvio.export_int8`)
=============  =====================================================================

Every engine decides before the encoder and runs it only for chosen frames. The command
line's ``--engine`` / ``--dtype`` words are checked in :mod:`vsvio.engine.choice`.
"""

from __future__ import annotations

import torch

from vsvio.engine.base import DTYPES, DecideFirstEngine, StepEngine, torch_dtype

#: Engine names and what they are (the same keys drive validation and ``--help``).
ENGINES: dict[str, str] = {
    "reference": "VIO.step, fp32, as vsvio evaluate runs it",
    "fast": "the optimised inference copy (fp32 or bf16)",
    "onnx": "the exported ONNX graphs through onnxruntime (fp32, or an int8 encoder)",
}


def build_engine(
    model,
    engine: str = "reference",
    dtype: str = "fp32",
    device: torch.device | str = "cpu",
    threads: int | None = None,
    calibration: str | None = None,
) -> StepEngine:
    """The engine named ``engine`` for ``model``.

    Args:
        model: a :class:`~vsvio.model.vio.VIO`, or an export folder opened as a
            :class:`~vsvio.export.ExportedModel` (the onnx engine only).
        engine: a key of :data:`ENGINES`.
        dtype: ``fp32``, ``bf16`` (the fast engine), ``int8`` (onnx) or ``auto``
            (:func:`vsvio.engine.choice.choose_engine`).
        device: where it runs.
        threads: intra-op threads of the onnx engine (``None``: torch's).
        calibration: int8 only, ``ROOT[:SEQS]`` (:mod:`vsvio.export_int8`).

    Raises:
        ModelError: an unknown engine or dtype, or a combination that does not exist.
        ExportError: int8 without a calibration or an earlier int8 export.
    """
    from vsvio.engine.choice import choose_engine

    return choose_engine(engine, dtype, str(device), calibration).build(model, device, threads)


__all__ = [
    "DTYPES",
    "ENGINES",
    "DecideFirstEngine",
    "StepEngine",
    "build_engine",
    "torch_dtype",
]
