"""Rendering a sequence's frames, in one process or in several (fork), in a fixed order.

Frames go out in chunks of :data:`CHUNK_FRAMES`; each process keeps one
:class:`~vsvio.sim.render.Renderer` (its road tiles and k-d trees) across its chunks.
Every frame's noise comes with its own seed, so the images do not depend on the number of
processes.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass

import numpy as np

from vsvio.progress import ProgressBar
from vsvio.sim.render import Renderer, RenderOptions
from vsvio.sim.world import World

MAX_WORKERS = 4  # rendering processes at most
PARALLEL_MIN_PIXELS = 4_000_000  # e.g. 300 frames of 64×208: below, one process is quicker
CHUNK_FRAMES = 25  # frames per rendering task


@dataclass(frozen=True)
class RenderJob:
    """Everything a rendering process needs besides the poses (sent once per process)."""

    world: World
    camera_matrix: np.ndarray
    resolution: tuple[int, int]
    options: RenderOptions
    with_depth: bool


def worker_count(workers: int | None, pixels: int) -> int:
    """Rendering processes for a sequence of ``pixels`` pixels: ``workers`` when given, else
    one per core (at most :data:`MAX_WORKERS`) from :data:`PARALLEL_MIN_PIXELS` on."""
    if "fork" not in multiprocessing.get_all_start_methods():
        return 1
    if workers is not None:
        return int(workers)
    if pixels < PARALLEL_MIN_PIXELS:
        return 1
    return max(1, min(MAX_WORKERS, len(os.sched_getaffinity(0))))


_WORKER_RENDERER: dict[str, object] = {}


def _init_worker(job: RenderJob) -> None:
    # One renderer per process keeps its road tiles and k-d trees across chunks.
    _WORKER_RENDERER["job"] = job
    _WORKER_RENDERER["renderer"] = Renderer(
        job.world, job.camera_matrix, job.resolution, job.options
    )


def _init_child(job: RenderJob) -> None:
    # Ctrl-C reaches the whole process group; the parent alone handles it (one message).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _init_worker(job)


def _render_chunk(
    poses: np.ndarray, settings: list[tuple]
) -> list[tuple[np.ndarray, np.ndarray | None]]:
    renderer = _WORKER_RENDERER["renderer"]
    with_depth = _WORKER_RENDERER["job"].with_depth
    out = []
    for pose, (exposure, sigma, noise_seed) in zip(poses, settings, strict=True):
        rgb, z = renderer.render(
            pose, exposure=exposure, noise_sigma=sigma, rng=np.random.default_rng(noise_seed)
        )
        out.append((rgb, z if with_depth else None))
    return out


def render_frames(
    job: RenderJob,
    poses: np.ndarray,
    settings: list[tuple],
    workers: int,
    bar: ProgressBar,
    label: str,
) -> tuple[list[np.ndarray], list[np.ndarray] | None]:
    """Render every frame, in ``workers`` processes when more than one."""
    task = bar.add_task(label, total=len(poses))
    chunk = CHUNK_FRAMES
    starts = list(range(0, len(poses), chunk))
    results: dict[int, list] = {}
    if workers <= 1:
        _init_worker(job)
        try:
            for start in starts:
                results[start] = _render_chunk(
                    poses[start : start + chunk], settings[start : start + chunk]
                )
                bar.advance(task, len(results[start]))
        finally:
            _WORKER_RENDERER.clear()
    else:
        # fork, not spawn: spawn re-runs the caller's main module (a script without a
        # __main__ guard, or `python -m vsvio`, would start over). The children only run
        # numpy/scipy, so threads the parent may hold (torch's pool) are never touched there.
        context = multiprocessing.get_context("fork")
        with ProcessPoolExecutor(
            workers, context, initializer=_init_child, initargs=(job,)
        ) as pool:
            futures = {
                pool.submit(
                    _render_chunk, poses[start : start + chunk], settings[start : start + chunk]
                ): start
                for start in starts
            }
            try:
                for future in as_completed(futures):
                    results[futures[future]] = future.result()
                    bar.advance(task, len(results[futures[future]]))
            except BaseException:
                # Ctrl-C: drop the queued chunks instead of rendering them all first
                pool.shutdown(wait=True, cancel_futures=True)
                raise
    frames = [frame for start in starts for frame in results[start]]
    images = [rgb for rgb, _ in frames]
    depths = [z for _, z in frames] if job.with_depth else None
    return images, depths
