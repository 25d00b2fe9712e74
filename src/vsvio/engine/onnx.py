"""The onnxruntime engine: the exported graphs, with the encoder graph run only when chosen.

It runs the graphs of :mod:`vsvio.export` in the same decision-first order as the torch
engines: ``policy.onnx`` (learned selections), then ``visual_encoder.onnx`` only for a
frame that uses vision, then ``step.onnx`` with the feature or zeros. fp32, or with an int8
encoder graph (:mod:`vsvio.export_int8`) and the other two in fp32.
"""

from __future__ import annotations

import numpy as np
import torch

from vsvio.conventions import IMU_WINDOW
from vsvio.engine.base import DecideFirstEngine
from vsvio.errors import ModelError
from vsvio.model.config import ModelConfig
from vsvio.model.vio import CORRECTION_DIM


class OnnxEngine(DecideFirstEngine):
    """Streaming through onnxruntime sessions.

    Args:
        graphs: serialised ``encoder``, ``step`` and ``policy`` graphs
            (:func:`vsvio.export.export_graphs` or :func:`vsvio.export.read_export`).
        config: the exported model's config (sizes of the state and the features).
        device: ``cpu``, or ``cuda`` where onnxruntime has its CUDA provider.
        threads: intra-op threads (``None``: torch's thread count).
        dtype: ``fp32``, or ``int8`` where ``graphs["encoder"]`` is the quantised encoder.

    Attributes:
        int8: the int8 encoder's record (what was quantised, the calibration), or ``None``.
    """

    name = "onnx"

    def __init__(
        self,
        graphs: dict[str, bytes],
        config: ModelConfig,
        device: torch.device | str = "cpu",
        threads: int | None = None,
        dtype: str = "fp32",
    ) -> None:
        from vsvio.export import require_onnx

        require_onnx(runtime_only=True)
        import onnxruntime as ort

        super().__init__("fp32", torch.device(device))
        self.dtype = dtype  # of the encoder, the only graph that differs
        self.int8: dict | None = None
        providers = ["CPUExecutionProvider"]
        if self.device.type == "cuda":
            if "CUDAExecutionProvider" not in ort.get_available_providers():
                raise ModelError("this onnxruntime has no CUDA provider; install "
                                 "onnxruntime-gpu or use --device cpu")  # fmt: skip
            providers.insert(0, "CUDAExecutionProvider")
        elif self.device.type != "cpu":
            raise ModelError(f"the onnx backend runs on cpu or cuda, not {self.device}")
        options = ort.SessionOptions()
        options.intra_op_num_threads = int(threads or torch.get_num_threads())
        options.inter_op_num_threads = 1
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        # Each session has its own thread pool, and an idle pool's threads spin for a while
        # after every run: three sessions on two cores then fight each other (measured: a
        # 1.5 ms step graph took 14 ms in the stream). No spinning.
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
        self.sessions = {key: ort.InferenceSession(data, options, providers=providers)
                         for key, data in graphs.items()}  # fmt: skip
        self.config = config
        h, w = config.image_size
        self._frames = [np.zeros((1, 3, h, w), np.uint8) for _ in range(2)]
        self._current = 0
        self._imu = np.zeros((1, IMU_WINDOW, 6), np.float32)
        self._zeros = np.zeros((1, config.v_dim), np.float32)
        self._feature = self._zeros
        state = (config.lstm_layers, 1, config.lstm_hidden)
        self._h, self._c = np.zeros(state, np.float32), np.zeros(state, np.float32)
        # under policy_correction the policy and step graphs take the last correction too
        self.tracks_correction = config.policy_correction
        self._correction = np.zeros((1, CORRECTION_DIM), np.float32)

    @classmethod
    def from_model(
        cls, model, device="cpu", threads: int | None = None, int8: bool = False,
        calibration: str | None = None,
    ) -> OnnxEngine:  # fmt: skip
        """Export ``model`` (or take its export from the cache) and open the graphs; with
        ``int8``, the encoder quantised on ``calibration`` (or the model's earlier
        ``vsvio export --int8``: :func:`vsvio.export_int8.int8_encoder`)."""
        from vsvio.export import cached_graphs

        graphs = dict(cached_graphs(model))
        record = None
        if int8:
            from vsvio.export_int8 import int8_encoder

            graphs["encoder"], record = int8_encoder(model, calibration)
        engine = cls(graphs, model.config, device=device, threads=threads,
                     dtype="int8" if int8 else "fp32")  # fmt: skip
        engine.int8 = record
        return engine

    def reset(self) -> None:
        self._h[:] = 0.0
        self._c[:] = 0.0
        self._correction = np.zeros((1, CORRECTION_DIM), np.float32)

    def push_frame(self, frame: torch.Tensor) -> None:
        self._current = 1 - self._current
        self._frames[self._current][0] = frame.numpy()

    def begin(self, imu: torch.Tensor) -> None:
        self._imu[0] = imu.numpy()

    def logits(self) -> torch.Tensor:
        inputs = {"imu": self._imu, "h": self._h, **self._correction_input()}
        (logits,) = self.sessions["policy"].run(None, inputs)
        return torch.from_numpy(logits).to(self.device)

    def encode(self) -> None:
        previous, current = self._frames[1 - self._current], self._frames[self._current]
        (self._feature,) = self.sessions["encoder"].run(
            None, {"previous": previous, "current": current}
        )

    def update(self, visual: bool) -> np.ndarray:
        pose, self._h, self._c = self._step(self._feature if visual else self._zeros)
        return pose

    def blind(self) -> np.ndarray:
        return self._step(self._zeros)[0]

    def correct(self, delta: np.ndarray) -> None:
        self._correction = np.asarray(delta, np.float32)[None]

    def _step(self, feature: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The step graph from the kept state: the pose ``(6,)`` and the new ``h``, ``c``."""
        inputs = {"imu": self._imu, "feature": feature, "h": self._h, "c": self._c,
                  **self._correction_input()}  # fmt: skip
        pose, _, h, c = self.sessions["step"].run(None, inputs)
        return pose[0].astype(np.float64), h, c

    def _correction_input(self) -> dict[str, np.ndarray]:
        return {"correction": self._correction} if self.tracks_correction else {}
