"""``--engine`` and ``--dtype``: the one vocabulary of ``vsvio run``, ``evaluate`` and ``bench``.

The same words give the same engine in every command. :func:`choose_engine` checks the
words, resolves ``auto`` and says why, so the commands only pass their options on:

=============  ==================  ====================================================
``--engine``   ``--dtype``         what runs
=============  ==================  ====================================================
``reference``  fp32                ``VIO.step`` (the numbers of training validation)
``fast``       fp32, bf16          the optimised torch step; bf16 where the CPU has
                                   AMX-BF16 or AVX512-BF16 (else emulated, and slower)
``onnx``       fp32, int8          onnxruntime; int8 runs a statically quantised visual
                                   encoder (:mod:`vsvio.export_int8`), the rest fp32
=============  ==================  ====================================================

``auto`` is fp32, except for ``fast`` on a CPU (or GPU) with native bf16. It never picks
int8: int8 changes the numbers, so it is only run when asked for.
"""

from __future__ import annotations

from dataclasses import dataclass

from vsvio.errors import ModelError

#: The dtypes each engine (:data:`vsvio.engine.ENGINES`) computes in.
SUPPORTED: dict[str, tuple[str, ...]] = {
    "reference": ("fp32",),
    "fast": ("fp32", "bf16"),
    "onnx": ("fp32", "int8"),
}
#: ``--engine`` choices.
ENGINE_CHOICES: tuple[str, ...] = tuple(SUPPORTED)
#: ``--dtype`` choices.
DTYPE_CHOICES: tuple[str, ...] = ("fp32", "bf16", "int8", "auto")


@dataclass(frozen=True)
class EngineChoice:
    """A checked ``--engine`` / ``--dtype`` pair.

    Attributes:
        engine: a key of :data:`SUPPORTED`.
        dtype: the concrete dtype (``auto`` resolved).
        why: one line for the console: what ``auto`` picked and why (for the engines with
            a choice), a warning for bf16 where it is emulated, else ``None``.
        calibration: the int8 calibration set, ``ROOT[:SEQS]`` (int8 only; ``None``: the
            model's earlier ``vsvio export --int8``).
    """

    engine: str
    dtype: str
    why: str | None = None
    calibration: str | None = None

    def build(self, model, device="cpu", threads: int | None = None):
        """The :class:`~vsvio.engine.base.StepEngine` for ``model``.

        Args:
            model: a :class:`~vsvio.model.vio.VIO`, or an export folder opened as a
                :class:`~vsvio.export.ExportedModel` (the onnx engine only).
            threads: intra-op threads of the onnx engine (``None``: torch's).

        Raises:
            ModelError: an export folder for another engine, or int8 for a folder without
                an int8 encoder (or with ``--calibration``: a folder is not re-quantised).
        """
        from vsvio.export import ExportedModel

        if isinstance(model, ExportedModel):  # graphs only: nothing else can run them
            return self._build_exported(model, device, threads)
        if self.engine == "reference":
            from vsvio.engine.reference import ReferenceEngine

            return ReferenceEngine(model, dtype=self.dtype, device=device)
        if self.engine == "fast":
            from vsvio.engine.fast import FastEngine

            return FastEngine(model, dtype=self.dtype, device=device)
        from vsvio.engine.onnx import OnnxEngine

        int8 = self.dtype == "int8"
        return OnnxEngine.from_model(model, device=device, threads=threads, int8=int8,
                                     calibration=self.calibration)  # fmt: skip

    def _build_exported(self, model, device, threads: int | None):
        """The onnx engine on an export folder's own graphs (its int8 encoder for int8)."""
        from vsvio.engine.onnx import OnnxEngine
        from vsvio.model.zoo import export_refusal

        if self.engine != "onnx":
            raise ModelError(export_refusal(model.folder))
        graphs = dict(model.graphs)
        if self.dtype == "int8":
            if self.calibration is not None or model.int8_encoder is None:
                raise ModelError(
                    f"{model.folder}: --dtype int8 runs the folder's own int8 encoder; "
                    "write one with vsvio export --int8 --calibration ROOT[:SEQS], or pass "
                    "the checkpoint to calibrate it here"
                )
            graphs["encoder"] = model.int8_encoder
        engine = OnnxEngine(graphs, model.config, device=device, threads=threads,
                            dtype=self.dtype)  # fmt: skip
        engine.int8 = model.int8 if self.dtype == "int8" else None
        return engine


def choose_engine(
    engine: str, dtype: str, device: str = "cpu", calibration: str | None = None
) -> EngineChoice:
    """Check ``--engine`` and ``--dtype`` and resolve ``auto``.

    Raises:
        ModelError: an unknown word, a combination no engine computes (``reference`` in
            bf16, ``fast`` in int8, …) or ``--calibration`` without int8.
    """
    if engine not in SUPPORTED:
        raise ModelError(f"--engine {engine!r}: choose one of {', '.join(ENGINE_CHOICES)}")
    if dtype not in DTYPE_CHOICES:
        raise ModelError(f"--dtype {dtype!r}: choose one of {', '.join(DTYPE_CHOICES)}")
    from vsvio.engine.cpu import native_bf16

    why = None
    if dtype == "auto":
        if engine == "fast":
            native, reason = native_bf16(str(device))
            dtype = "bf16" if native else "fp32"
        else:  # the reference engine is fp32 only: nothing to say
            dtype, reason = "fp32", "int8 changes the numbers, so it runs only when asked for"
        if engine != "reference":
            why = f"dtype auto → {dtype}: {reason}"
    elif dtype not in SUPPORTED[engine]:
        owners = [name for name, dtypes in SUPPORTED.items() if dtype in dtypes]
        raise ModelError(
            f"--engine {engine} --dtype {dtype}: the {engine} engine runs "
            f"{' or '.join(SUPPORTED[engine])}; {dtype} needs --engine {' or '.join(owners)}"
        )
    elif dtype == "bf16":
        native, reason = native_bf16(str(device))
        if not native:
            why = f"warning: --dtype bf16: {reason}; expect it slower than fp32"
    if calibration is not None and dtype != "int8":
        raise ModelError(f"--calibration {calibration}: only --dtype int8 is calibrated")
    return EngineChoice(engine, dtype, why, calibration)
