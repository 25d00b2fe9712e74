"""The fast torch engine: the streaming step for deployment, in fp32 or bf16.

It copies the trained weights once into :class:`~vsvio.engine.fast_parts.FastEncoder` and
:class:`~vsvio.engine.fast_parts.FastLSTM`, turns the small parts (inertial encoder,
policy, regressor) into fp32 functional ops with BatchNorm folded
(:mod:`vsvio.engine.fast_small`), and reuses every buffer between steps: the two
uint8 frames, the channels-last pair, the features and the state. A frame is normalised
only when the encoder runs, so a skipped frame costs one uint8 copy. Under
``rotation_prior=gyro`` the gyro's rotation is integrated on the CPU (numpy, float64) from
the CPU samples and added to the regressed angles, as ``VIO.regress`` does.

On CUDA it can replay the four parts as CUDA graphs (one launch each instead of dozens of
small kernels); the graphs read and write only the engine's fixed buffers. This path has
not been measured on a GPU yet.

The engine is a snapshot: weights changed later (training) do not reach it. Its numerics
differ from the reference engine's by float rounding (fp32) or by bf16's 8-bit mantissa
(checked against tolerances in ``tests/engine``).
"""

from __future__ import annotations

import copy
import logging
from collections.abc import Callable

import numpy as np
import torch

from vsvio.conventions import IMU_WINDOW
from vsvio.data.preprocess import normalize_
from vsvio.engine.base import DecideFirstEngine, torch_dtype
from vsvio.engine.fast_parts import PACK_MIN_WEIGHTS, FastEncoder, FastLSTM
from vsvio.engine.fast_small import folded_ops, gyro_euler_numpy, run_ops
from vsvio.errors import ModelError
from vsvio.model.step_layers import step_layers
from vsvio.model.vio import CORRECTION_DIM, VIO

logger = logging.getLogger(__name__)


def _frozen_copy(module: torch.nn.Module, device: torch.device) -> torch.nn.Module:
    part = copy.deepcopy(module).to(device).eval()
    for p in part.parameters():
        p.requires_grad_(False)
    return part


def _frozen_ops(modules: list[torch.nn.Module | None], device: torch.device) -> list:
    """:func:`folded_ops` of a copy: the ops must not share storage with weights that train
    on."""
    return folded_ops([None if m is None else _frozen_copy(m, device) for m in modules])


class FastEngine(DecideFirstEngine):
    """The optimised streaming step.

    Args:
        model: the trained network (copied; left as it is).
        dtype: ``"fp32"`` or ``"bf16"`` for the encoder and the LSTM weights (the small
            parts and the LSTM state stay fp32).
        device: ``cpu`` or a CUDA device.
        cuda_graphs: on CUDA, capture the parts as CUDA graphs (falls back to eager, with a
            warning, if capturing fails).
    """

    name = "fast"

    def __init__(
        self,
        model: VIO,
        dtype: str = "bf16",
        device: torch.device | str = "cpu",
        cuda_graphs: bool = True,
    ) -> None:
        device = torch.device(device)
        if device.type == "cuda" and not torch.cuda.is_available():
            raise ModelError(f"device {device} asked for, but this torch has no CUDA device")
        if device.type not in ("cpu", "cuda"):
            raise ModelError(f"the fast engine runs on cpu or cuda, not {device}")
        super().__init__(dtype, device)
        cfg = model.config
        self.torch_dtype = torch_dtype(dtype)
        self.image_size = tuple(cfg.image_size)
        # concatenation fusion: the LSTM's visual columns are a matrix a skipped frame skips
        self.split_visual = model.visual_columns > 0
        self.gyro_prior = cfg.rotation_prior == "gyro"
        self.residual_scale = float(cfg.rotation_residual_scale)
        self.inertial_with_vision = cfg.inertial_with_vision
        self.tracks_correction = model.tracks_correction
        with torch.no_grad():
            layers = step_layers(model)
            self._inertial_ops = _frozen_ops(layers.inertial_conv, device)
            self._inertial_proj = _frozen_ops(layers.inertial_proj, device)
            self._policy_ops = _frozen_ops(layers.policy, device)
            self._regressor_ops = _frozen_ops(layers.regressor, device)
            self.fusion = _frozen_copy(layers.fusion, device)
            self.encoder = FastEncoder(layers.visual, self.torch_dtype, device)
            # bf16 pays for the LSTM only when its weights are big enough to be bound by
            # memory (the paper's 2x1024: 2.2x); the tiny preset's 96 units stay fp32
            rnn = layers.lstm
            big = sum(p.numel() for p in rnn.parameters()) >= PACK_MIN_WEIGHTS
            self.lstm = FastLSTM(rnn, model.visual_columns,
                                 self.torch_dtype if big else torch.float32, device)  # fmt: skip
        h, w = self.image_size
        layers, hidden = cfg.lstm_layers, cfg.lstm_hidden
        self._frames = [torch.zeros(3, h, w, dtype=torch.uint8, device=device) for _ in range(2)]
        self._current = 0  # index into _frames
        self._pair_nchw = torch.zeros(1, 6, h, w, device=device, dtype=self.torch_dtype)
        self._pair = self._pair_nchw.contiguous(memory_format=torch.channels_last)
        self._imu = torch.zeros(1, IMU_WINDOW, 6, device=device)
        self._fi = torch.zeros(1, cfg.i_dim, device=device)
        self._fv = torch.zeros(1, cfg.v_dim, device=device)
        self._zero_fv = torch.zeros(1, 1, cfg.v_dim, device=device)
        self._zero_fi = torch.zeros(1, cfg.i_dim, device=device)
        self._logits = torch.zeros(1, 2, device=device)
        self._pose = torch.zeros(1, 6, device=device)
        self._h = torch.zeros(layers, 1, hidden, device=device)
        self._c = torch.zeros(layers, 1, hidden, device=device)
        # under policy_correction: the last visual gap's correction, and the blind branch's
        # state and pose (a scratch copy: the blind step must not move the real state)
        self._correction = torch.zeros(1, CORRECTION_DIM, device=device)
        self._h_blind, self._c_blind = torch.zeros_like(self._h), torch.zeros_like(self._c)
        self._pose_blind = torch.zeros(1, 6, device=device)
        self._graphs: dict[str, Callable[[], None]] = {}
        if device.type == "cuda" and cuda_graphs:
            self._capture_graphs()
        self.reset()

    # ------------------------------------------------------------------ frame handling

    def reset(self) -> None:
        self._h.zero_()
        self._c.zero_()
        self._correction.zero_()

    def push_frame(self, frame: torch.Tensor) -> None:
        self._current = 1 - self._current
        self._frames[self._current].copy_(frame, non_blocking=True)

    def _fill_pair(self) -> None:
        # Normalise in NCHW (contiguous slices), then one NCHW → NHWC conversion for the
        # channels-last first conv: 1.6x faster than writing the interleaved NHWC buffer
        # directly, which PyTorch does element by element (bench/NOTES.md §7).
        prev, cur = self._frames[1 - self._current], self._frames[self._current]
        nchw = self._pair_nchw
        nchw[0, :3].copy_(prev)
        nchw[0, 3:].copy_(cur)
        self._pair.copy_(normalize_(nchw))

    # ------------------------------------------------------- the four parts (static I/O)

    def _begin_static(self) -> None:
        x = run_ops(self._inertial_ops, self._imu.transpose(1, 2))  # conv over time
        self._fi.copy_(run_ops(self._inertial_proj, x.flatten(1)))

    def _logits_static(self) -> None:
        parts = [self._fi, self._h[-1]]
        if self.tracks_correction:
            parts.append(self._correction)
        self._logits.copy_(run_ops(self._policy_ops, torch.cat(parts, dim=-1)))

    def _encode_static(self) -> None:
        self._fv.copy_(self.encoder(self._pair))

    def _update_static(self, visual: bool) -> None:
        self._pose.copy_(self._lstm_and_regress(visual, self._h, self._c))

    def _blind_static(self) -> None:
        self._h_blind.copy_(self._h)
        self._c_blind.copy_(self._c)
        self._pose_blind.copy_(self._lstm_and_regress(False, self._h_blind, self._c_blind))

    def _lstm_and_regress(self, visual: bool, h: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """The LSTM step from ``h, c`` (overwritten) and the regressor: ``(1, 6)``."""
        fv = self._fv if visual else None
        # under inertial_with_vision=false a seen gap's LSTM input is [fv, 0] (VIO.recur)
        fi = self._zero_fi if visual and not self.inertial_with_vision else self._fi
        if self.split_visual:
            top = self.lstm.step(fi, h, c, visual=fv)
        else:
            fv3 = self._fv[:, None] if visual else self._zero_fv
            fused = self.fusion(fv3, fi[:, None])[:, 0]
            top = self.lstm.step(fused, h, c)
        return run_ops(self._regressor_ops, top)

    def _run(self, name: str, fn: Callable[[], None]) -> None:
        graph = self._graphs.get(name)
        (graph or fn)()

    # --------------------------------------------------------------- engine interface

    @torch.inference_mode()
    def begin(self, imu: torch.Tensor) -> None:
        self._imu[0].copy_(imu, non_blocking=True)
        self._run("begin", self._begin_static)
        if self.gyro_prior:  # on the CPU, from the CPU samples: outside any CUDA graph
            self._prior = gyro_euler_numpy(imu.numpy())

    @torch.inference_mode()
    def logits(self) -> torch.Tensor:
        self._run("logits", self._logits_static)
        return self._logits

    @torch.inference_mode()
    def encode(self) -> None:
        self._fill_pair()
        self._run("encode", self._encode_static)

    @torch.inference_mode()
    def update(self, visual: bool) -> np.ndarray:
        self._run("update_visual" if visual else "update_skip",
                  lambda: self._update_static(visual))  # fmt: skip
        return self._with_prior(self._pose)

    @torch.inference_mode()
    def blind(self) -> np.ndarray:
        self._run("blind", self._blind_static)
        return self._with_prior(self._pose_blind)

    @torch.inference_mode()
    def correct(self, delta: np.ndarray) -> None:
        self._correction.copy_(torch.from_numpy(delta).to(torch.float32)[None],
                               non_blocking=True)  # fmt: skip

    def _with_prior(self, pose: torch.Tensor) -> np.ndarray:
        out = pose[0].to("cpu", torch.float64).numpy()
        if self.gyro_prior:  # as VIO.regress: the gyro's angles plus the scaled regressed ones
            out[:3] = out[:3] * self.residual_scale + self._prior
        return out

    # ------------------------------------------------------------------- CUDA graphs

    def _capture_graphs(self) -> None:
        parts = {
            "begin": self._begin_static,
            "logits": self._logits_static,
            "encode": self._encode_static,
            "update_visual": lambda: self._update_static(True),
            "update_skip": lambda: self._update_static(False),
        }
        if self.tracks_correction:
            parts["blind"] = self._blind_static
        try:
            with torch.inference_mode():
                # warm-up on a side stream (cuDNN picks its algorithms), as torch's docs ask
                stream = torch.cuda.Stream(self.device)
                stream.wait_stream(torch.cuda.current_stream(self.device))
                with torch.cuda.stream(stream):
                    for _ in range(3):
                        for fn in parts.values():
                            fn()
                torch.cuda.current_stream(self.device).wait_stream(stream)
                for name, fn in parts.items():
                    graph = torch.cuda.CUDAGraph()
                    with torch.cuda.graph(graph):
                        fn()
                    self._graphs[name] = graph.replay
        except RuntimeError as exc:  # e.g. an op that cannot be captured on this build
            logger.warning("CUDA graph capture failed (%s); running the step eagerly", exc)
            self._graphs.clear()
        self.reset()  # the warm-up stepped the state
