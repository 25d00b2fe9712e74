"""Image preprocessing shared by training windows, the frame cache and streaming inference.

There is exactly one path from a camera image to the model's input, so that streaming
``push`` sees what training saw, bit for bit:

1. :func:`resize_uint8`: HxWx3 (or HxW grey) uint8 → ``(3, h, w)`` uint8 at the model's
   input size (bilinear with antialiasing, rounded back to uint8). The frame cache stores
   exactly this.
2. :func:`normalize`: uint8 → float32 ``x/255 - 0.5``, as the paper's code did
   (:func:`normalize_` in place, for a buffer an engine reuses).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from vsvio.errors import DataError


def as_rgb(image: np.ndarray) -> np.ndarray:
    """Return an ``(H, W, 3)`` uint8 view of an RGB or grey image (grey is repeated)."""
    image = np.asarray(image)
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    elif image.ndim == 3 and image.shape[2] == 1:
        image = np.repeat(image, 3, axis=2)
    elif image.ndim == 3 and image.shape[2] == 4:
        image = image[:, :, :3]
    if image.ndim != 3 or image.shape[2] != 3:
        raise DataError(f"expected an HxW or HxWx3 image, got shape {image.shape}")
    if image.dtype != np.uint8:
        raise DataError(f"expected a uint8 image, got {image.dtype}")
    return image


def resize_uint8(image: np.ndarray, size: tuple[int, int]) -> torch.Tensor:
    """Resize one image to ``size = (h, w)``.

    Args:
        image: ``(H, W, 3)`` or ``(H, W)`` uint8.

    Returns:
        ``(3, h, w)`` uint8 tensor.
    """
    rgb = torch.from_numpy(np.ascontiguousarray(as_rgb(image))).permute(2, 0, 1)
    if tuple(rgb.shape[1:]) == tuple(size):
        return rgb.contiguous()
    resized = F.interpolate(
        rgb[None].float(), size=tuple(size), mode="bilinear", align_corners=False, antialias=True
    )[0]
    return resized.round_().clamp_(0, 255).to(torch.uint8)


def normalize(images: torch.Tensor) -> torch.Tensor:
    """uint8 ``(..., 3, h, w)`` → float32 ``x/255 - 0.5``."""
    return normalize_(images.to(torch.float32))


def normalize_(pixels: torch.Tensor) -> torch.Tensor:
    """Pixel values 0…255 held in a float32 or bfloat16 tensor → ``x/255 - 0.5``, in place.

    The one definition of the model's input scale: :func:`normalize`, the fast engine's
    reused input buffer and the ONNX encoder graph all call it.
    """
    if pixels.dtype == torch.bfloat16:
        # (x - 127.5) / 255 is x/255 - 0.5 with one rounding: a uint8 value and x - 127.5
        # are exact in bf16's 8 significant bits, so only the division rounds
        return pixels.sub_(127.5).div_(255.0)
    return pixels.div_(255.0).sub_(0.5)
