"""Streaming inference: one frame in, one pose out, the visual encoder run only when chosen.

The decision for a frame gap is taken before any visual work (from the IMU window and the
previous LSTM state), so a skipped frame costs only the inertial encoder, the policy (for
``learned``) and one LSTM step. Images go through :mod:`vsvio.data.preprocess` exactly as
training windows do.
"""

from __future__ import annotations

import inspect
import logging
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from vsvio.camera_check import CameraCheck
from vsvio.conventions import IMU_PER_FRAME, IMU_WINDOW, imu_samples
from vsvio.data.preprocess import resize_uint8
from vsvio.engine import StepEngine, build_engine
from vsvio.errors import ModelError
from vsvio.geometry import pose_from_vector
from vsvio.model.selection import Selection, parse_selection, privileged_refusal
from vsvio.model.vio import VIO

logger = logging.getLogger(__name__)


@dataclass
class StepResult:
    """One streaming step (frame gap ``k-1 → k``).

    Attributes:
        pose: ``(4, 4)`` float64 camera pose of frame ``k`` in the world frame.
        rel_pose: ``(6,)`` float64 ``[rx, ry, rz (rad), tx, ty, tz (m)]`` of the gap.
        used_visual: whether the visual encoder ran for this gap.
        p_visual: the policy's probability of using vision (learned strategies after the
            forced first step), else ``None``.
        camera_fault: why the camera check took the gap blind (``"blank"``, ``"frozen"``,
            ``"stale"``: :mod:`vsvio.camera_check`), or ``None``.
    """

    pose: np.ndarray
    rel_pose: np.ndarray
    used_visual: bool
    p_visual: float | None
    camera_fault: str | None = None


class StreamingVIO:
    """Push frames and IMU windows one at a time; get poses back.

    Args:
        model: a :class:`~vsvio.model.vio.VIO` in eval mode (``model.eval()``; streaming is
            inference, and the mode stays the caller's); moved to ``device``. Or an export
            folder opened by :func:`vsvio.export.load_export` (``engine="onnx"``).
        selection: a selection string (``learned``, ``learned:0.5``, ``regular:5`` …).
        device: where the model runs.
        seed: seed of the generator used by sampling strategies (``learned``, ``random:P``).
        engine: how a step is computed (:data:`vsvio.engine.ENGINES`): ``reference``
            (the model's own step, the numerics of ``vsvio evaluate``), ``fast`` (the optimised
            copy, for deployment and ``vsvio bench``) or ``onnx`` (onnxruntime); or a
            ready :class:`~vsvio.engine.StepEngine`.
        dtype: ``fp32`` or ``bf16`` (the fast engine only).
        camera_check: take a gap blind where its frames cannot show the motion (a blank or
            frozen frame, :mod:`vsvio.camera_check`), whatever the selection decides.
    """

    def __init__(
        self,
        model: VIO,
        selection: str | Selection = "learned",
        device: torch.device | str = "cpu",
        seed: int = 0,
        engine: str | StepEngine = "reference",
        dtype: str = "fp32",
        camera_check: bool = True,
    ) -> None:
        self.device = torch.device(device)
        # an export folder (vsvio.export.ExportedModel) holds graphs, not a module
        self.model = model.to(self.device) if isinstance(model, torch.nn.Module) else model
        self.selection = parse_selection(selection)
        if self.selection.privileged and isinstance(engine, str):
            # only an engine that holds the ground truth (the evaluation's oracle) can run it
            raise ModelError(privileged_refusal(self.selection.spec))
        self.seed = seed
        self.image_size = tuple(model.config.image_size)
        if isinstance(engine, str):
            engine = build_engine(self.model, engine, dtype=dtype, device=self.device)
        self.engine = engine
        if camera_check and "camera_ok" not in inspect.signature(engine.step).parameters:
            # say so now, not at the first black frame
            raise ModelError(f"the {engine.name} engine's step() takes no camera_ok (see "
                             "StepEngine.step); add it, or pass camera_check=False")  # fmt: skip
        self.camera = CameraCheck() if camera_check else None
        self.reset()

    @classmethod
    def from_checkpoint(
        cls,
        path: str | os.PathLike,
        selection: str | Selection | None = None,
        device: torch.device | str = "cpu",
        seed: int = 0,
        engine: str = "reference",
        dtype: str = "fp32",
        camera_check: bool = True,
    ) -> StreamingVIO:
        """Load a vsvio checkpoint, a shipped model's name, or (with ``engine="onnx"``) a
        folder written by ``vsvio export`` (see :func:`vsvio.engine.source.load_source`).
        Without ``selection`` it decides as the checkpoint records
        (:func:`vsvio.model.selection.own_selection`)."""
        from vsvio.engine.source import load_source
        from vsvio.model.selection import own_selection

        model, meta = load_source(path, engine=engine, device=device)
        selection = own_selection(meta) if selection is None else selection
        return cls(model, selection=selection, device=device, seed=seed, engine=engine,
                   dtype=dtype, camera_check=camera_check)  # fmt: skip

    def reset(self, initial_pose: np.ndarray | None = None) -> None:
        """Start a new sequence at ``initial_pose`` (4x4, identity by default); reseeds."""
        pose = np.eye(4) if initial_pose is None else np.asarray(initial_pose, dtype=np.float64)
        if pose.shape != (4, 4):
            raise ModelError(f"initial_pose must be 4x4, got shape {pose.shape}")
        self.pose = pose.copy()
        self._has_frame = False
        self.engine.reset()
        if self.camera is not None:
            self.camera.reset()
        self.generator = torch.Generator(self.engine.device).manual_seed(self.seed)
        self.steps = 0
        self.visual_steps = 0

    @property
    def usage(self) -> float:
        """Fraction of the gaps so far on which the visual encoder ran."""
        return self.visual_steps / self.steps if self.steps else 0.0

    def push(self, image: np.ndarray, imu: np.ndarray | None) -> StepResult | None:
        """Add one camera frame and the IMU window that ends at it.

        Args:
            image: ``(H, W, 3)`` or ``(H, W)`` uint8, any size (resized as in training).
            imu: ``(11, 6)`` samples from the previous frame to this one; ignored (may be
                ``None``) on the first push.

        Returns:
            ``None`` for the first frame (it is only stored), else a :class:`StepResult`.
        """
        return self.push_resized(resize_uint8(image, self.image_size), imu)

    @torch.inference_mode()
    def push_resized(
        self, frame: torch.Tensor | np.ndarray, imu: np.ndarray | torch.Tensor | None
    ) -> StepResult | None:
        """:meth:`push` for a frame already at the model size: ``(3, h, w)`` uint8.

        This is what the frame cache stores (``resize_uint8`` output), so evaluation can
        skip decoding and resizing.
        """
        frame = torch.as_tensor(frame)
        if frame.dtype != torch.uint8 or tuple(frame.shape) != (3, *self.image_size):
            raise ModelError(f"frame must be (3, {self.image_size[0]}, {self.image_size[1]}) "
                             f"uint8, got {tuple(frame.shape)} {frame.dtype}")  # fmt: skip
        first = not self._has_frame
        if not first:  # checked before any state moves
            window = torch.as_tensor(imu, dtype=torch.float32)
            if tuple(window.shape) != (IMU_WINDOW, 6):
                raise ModelError(f"imu must be ({IMU_WINDOW}, 6), got {tuple(window.shape)}")
        fault = None if self.camera is None else self.camera.push(frame)
        self.engine.push_frame(frame)
        if first:  # the first frame closes no gap: it is only stored
            self._has_frame = True
            return None
        checked = {} if self.camera is None else {"camera_ok": fault is None}
        rel_pose, used, prob = self.engine.step(
            window.cpu(), self.selection, self.steps, self.generator, **checked
        )
        self.pose = self.pose @ pose_from_vector(rel_pose)
        self.steps += 1
        self.visual_steps += int(used)
        p_visual = prob if self.selection.uses_policy and self.steps > 1 else None
        return StepResult(self.pose.copy(), rel_pose, used, p_visual, fault)

    def run(
        self, frames: torch.Tensor | np.ndarray, imu: np.ndarray | torch.Tensor
    ) -> dict[str, np.ndarray]:
        """Stream a whole pre-resized sequence from the current state (one push per frame).

        Args:
            frames: ``(N, 3, h, w)`` uint8 (``resize_uint8`` output, e.g. the frame cache).
            imu: ``(10(N-1)+1, 6)`` samples; gap ``k`` uses ``imu[10k : 10k+11]``.

        Returns:
            ``rel_poses (N-1, 6)``, ``poses (N, 4, 4)`` (the first is the pose before the
            first push), ``decisions (N-1,)`` int {0, 1} and ``probs (N-1,)`` (NaN where
            there was no policy probability).
        """
        frames = torch.as_tensor(frames)
        imu = np.asarray(imu, dtype=np.float32)
        n = len(frames)
        if imu.shape != (imu_samples(n), 6):
            raise ModelError(f"imu must be (10(N-1)+1, 6) = ({imu_samples(n)}, 6) for {n} "
                             f"frames, got {imu.shape}")  # fmt: skip
        windows = (imu[IMU_PER_FRAME * (k - 1) : IMU_PER_FRAME * k + 1] for k in range(1, n))
        out = self.stream(zip(frames, [None, *windows], strict=True), resized=True)
        del out["seconds"]
        return out

    def stream(
        self,
        pushes: Iterable[tuple[Any, np.ndarray | None]],
        resized: bool = False,
        after_push: Callable[[], None] | None = None,
    ) -> dict[str, np.ndarray]:
        """Push ``(frame, imu window)`` pairs in order from the current state: the one loop
        that :meth:`run` and ``vsvio evaluate`` (:func:`vsvio.evaluate.run_sequence`) use.

        Args:
            pushes: ``(image, imu)`` as :meth:`push` takes them (``imu`` ignored on the first),
                or, with ``resized``, ``(frame, imu)`` as :meth:`push_resized` takes them.
            resized: the frames are already at the model size.
            after_push: called after every push (e.g. a progress bar).

        Returns:
            ``rel_poses (N-1, 6)``, ``poses (N, 4, 4)`` (the first is the pose before the
            first push), ``decisions (N-1,)`` int {0, 1}, ``probs (N-1,)`` (NaN where there
            was no policy probability) and ``seconds (N-1,)``, the wall time of each push
            after the first.
        """
        push = self.push_resized if resized else self.push
        poses, rel, decisions, probs, seconds = [self.pose.copy()], [], [], [], []
        for k, (frame, imu) in enumerate(pushes):
            tick = time.perf_counter()
            r = push(frame, imu)
            if k > 0:  # the first push only stores the frame
                seconds.append(time.perf_counter() - tick)
                rel.append(np.array(r.rel_pose, dtype=np.float64))  # engines may reuse it
                poses.append(r.pose)
                decisions.append(int(r.used_visual))
                probs.append(np.nan if r.p_visual is None else float(r.p_visual))
            if after_push is not None:
                after_push()
        return {
            "rel_poses": np.array(rel, dtype=np.float64).reshape(-1, 6),
            "poses": np.array(poses, dtype=np.float64),
            "decisions": np.array(decisions, dtype=np.int64),
            "probs": np.array(probs, dtype=np.float64),
            "seconds": np.array(seconds, dtype=np.float64),
        }
