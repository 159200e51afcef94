"""Random-shift augmentation (DrQ / TD-MPC): replicate-pad by ``pad`` pixels, crop back at a random offset."""

from __future__ import annotations

import torch as th


def replicate_pad(images: th.Tensor, pad: int) -> th.Tensor:
    """Pad the last two axes of ``(..., H, W)`` by repeating the edge pixels (any dtype, uint8 included)."""
    *lead, height, width = images.shape
    out = images.new_empty(*lead, height + 2 * pad, width + 2 * pad)
    out[..., pad : pad + height, pad : pad + width] = images
    out[..., :pad, pad : pad + width] = images[..., :1, :]
    out[..., pad + height :, pad : pad + width] = images[..., -1:, :]
    out[..., :pad] = out[..., pad : pad + 1]
    out[..., pad + width :] = out[..., pad + width - 1 : pad + width]
    return out


def random_shift(frames: th.Tensor, pad: int = 4, generator: th.Generator | None = None) -> th.Tensor:
    """Shift images ``(B, ..., H, W)`` by whole pixels in [-pad, pad]; one shift per batch row, shared by all its
    other axes (the frames and time steps of one sampled window move together)."""
    if pad == 0:
        return frames
    height, width = frames.shape[-2:]
    padded = replicate_pad(frames, pad)
    offsets = th.randint(0, 2 * pad + 1, (frames.shape[0], 2), generator=generator).tolist()
    out = th.empty_like(frames)
    # Per-row slice copies: torch's uint8 gather kernels are several times slower than these strided copies.
    for row, (dy, dx) in enumerate(offsets):
        out[row] = padded[row, ..., dy : dy + height, dx : dx + width]
    return out
