"""Typed errors of perception, built on builtins so callers can catch either.

Hierarchy::

    Exception
    └── PerceptionError                      anything perception refuses or cannot do
        ├── WeightsError                     the segmenter's weights cannot be used
        │   ├── WeightsMissingError (FileNotFoundError)   no weights file
        │   └── WeightsCorruptError (ValueError)          not a loadable YOLO checkpoint
        ├── FrameError (ValueError)          a frame perception cannot read (shape, no depth)
        ├── ConfigError (ValueError)         a bad perception setting
        └── TrainingError (RuntimeError)     training produced no weights
"""

from __future__ import annotations


class PerceptionError(Exception):
    """Base of every perception error."""


class WeightsError(PerceptionError):
    """The segmenter's weights cannot be used."""


class WeightsMissingError(WeightsError, FileNotFoundError):
    """The weights file does not exist."""


class WeightsCorruptError(WeightsError, ValueError):
    """The weights file exists but is not a loadable YOLO segmentation checkpoint."""


class FrameError(PerceptionError, ValueError):
    """A frame perception cannot read: wrong shape, or no usable depth."""


class ConfigError(PerceptionError, ValueError):
    """A bad perception setting; the message names the field."""


class TrainingError(PerceptionError, RuntimeError):
    """Training finished without usable weights."""
