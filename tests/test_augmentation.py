import torch as th

from sb3_boos.tdmpc.augmentation import random_shift, replicate_pad


def test_replicate_pad_repeats_edges():
    x = th.arange(9, dtype=th.uint8).view(1, 3, 3)
    padded = replicate_pad(x, 2)
    assert padded.shape == (1, 7, 7) and padded.dtype == th.uint8
    assert padded[0, 0, 0] == 0 and padded[0, -1, -1] == 8 and padded[0, 0, 3] == 1
    assert th.equal(padded[0, 2:5, 2:5], x[0])


def test_shift_is_a_translation_shared_along_a_window():
    x = th.randint(0, 255, (16, 5, 3, 12, 12), dtype=th.uint8)  # (B, frames, C, H, W)
    shifted = random_shift(x, pad=2, generator=th.Generator().manual_seed(0))
    assert shifted.shape == x.shape and shifted.dtype == th.uint8
    padded = replicate_pad(x, 2)
    moved = 0
    for b in range(16):
        matches = [(dy, dx) for dy in range(5) for dx in range(5)
                   if th.equal(shifted[b], padded[b, ..., dy : dy + 12, dx : dx + 12])]  # fmt: skip
        assert matches, "every row is one whole-pixel translation of all its frames"
        moved += (2, 2) not in matches
    assert moved > 8, "shifts differ across the batch"


def test_zero_pad_is_identity():
    x = th.rand(2, 3, 8, 8)
    assert random_shift(x, pad=0) is x
