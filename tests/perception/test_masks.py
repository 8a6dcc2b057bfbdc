"""Overlapping instance masks: which box a shared pixel belongs to."""

from __future__ import annotations

import numpy as np

from perception.features import lab_image
from perception.perceive import _mask_nms, exclusive_masks
from perception.segment import Detection

RED, YELLOW = (170, 20, 20), (200, 170, 30)


def _small_red_box_on_a_wide_yellow_one() -> tuple[np.ndarray, Detection, Detection]:
    """An image with a red box (rows 10-39) on a yellow one (rows 40-89), and the
    masks a segmenter gave: the yellow one bled up over the red box's lower 20 rows."""
    rgb = np.zeros((100, 120, 3), dtype=np.uint8)
    rgb[10:40, 50:80] = RED
    rgb[40:90, 10:110] = YELLOW
    yellow = np.zeros(rgb.shape[:2], dtype=bool)
    yellow[20:90, 10:110] = True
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
