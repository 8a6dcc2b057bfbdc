"""Overlapping instance masks: which box a shared pixel belongs to."""

from __future__ import annotations

import numpy as np

from perception.features import lab_image
from perception.perceive import _mask_nms, exclusive_masks
from perception.segment import Detection

RED, YELLOW = (170, 20, 20), (200, 170, 30)


def _small_red_box_on_a_wide_yellow_one(
    bleed_from: int = 20, yellow_to: int = 90
) -> tuple[np.ndarray, Detection, Detection]:
    """An image with a red box (rows 10-39) on a yellow one (rows 40 to ``yellow_to``),
    and the masks a segmenter gave: the yellow one bled up over the red box from row
    ``bleed_from``."""
    rgb = np.zeros((100, 120, 3), dtype=np.uint8)
    rgb[10:40, 50:80] = RED
    rgb[40:yellow_to, 10:110] = YELLOW
    yellow = np.zeros(rgb.shape[:2], dtype=bool)
    yellow[bleed_from:yellow_to, 10:110] = True
    red = np.zeros_like(yellow)
    red[10:40, 50:80] = True
    return rgb, Detection(yellow, "box", 0.48), Detection(red, "box", 0.46)


def test_a_mask_that_bled_over_a_box_of_another_colour_does_not_suppress_it() -> None:
    rgb, yellow, red = _small_red_box_on_a_wide_yellow_one()
    assert _mask_nms([yellow, red]) == [yellow]  # by cover alone the red box is lost
    assert _mask_nms([yellow, red], lab_image(rgb)) == [yellow, red]


def test_a_duplicate_of_the_same_colour_is_still_suppressed() -> None:
    rgb, yellow, _ = _small_red_box_on_a_wide_yellow_one()
    half = np.zeros_like(yellow.mask)
    half[40:90, 10:60] = True
    assert _mask_nms([yellow, Detection(half, "box", 0.3)], lab_image(rgb)) == [yellow]


def test_contested_pixels_go_to_the_mask_of_their_colour() -> None:
    rgb, yellow, red = _small_red_box_on_a_wide_yellow_one()
    by_depth = exclusive_masks([yellow.mask, red.mask])
    by_colour = exclusive_masks([yellow.mask, red.mask], lab_image(rgb))
    assert by_depth[1].sum() < red.mask.sum()  # the yellow mask took part of the red face
    assert by_colour[1].sum() == red.mask.sum()  # every red pixel is the red box's
    assert not (by_colour[0] & by_colour[1]).any()


def test_a_noisy_duplicate_of_one_colour_is_suppressed() -> None:
    # Two masks of one box, shifted a few pixels, on a face with sensor noise: which
    # of two equal colours a pixel is nearer to is noise, not a second box.
    rng = np.random.default_rng(0)
    rgb = np.clip(rng.normal(128, 2, (120, 160, 3)), 0, 255).astype(np.uint8)
    a = np.zeros(rgb.shape[:2], dtype=bool)
    a[20:100, 20:140] = True
    b = np.zeros_like(a)
    b[22:100, 26:146] = True
    first = Detection(a, "box", 0.9)
    assert _mask_nms([first, Detection(b, "box", 0.8)], lab_image(rgb)) == [first]


def test_a_small_box_mostly_inside_anothers_bleed_keeps_its_pixels() -> None:
    # The yellow mask covers three quarters of the red box: the yellow median must come
    # from the pixels only it holds, or it turns red and takes the red box's pixels.
    rgb, yellow, red = _small_red_box_on_a_wide_yellow_one(bleed_from=18, yellow_to=60)
    _, red_px = exclusive_masks([yellow.mask, red.mask], lab_image(rgb))
    assert red_px.sum() == red.mask.sum()
