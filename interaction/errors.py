"""Typed errors of the interaction layer (words, LLM, speech).

Every error is an :class:`InteractionError` and also a builtin, so callers can
catch either::

    Exception
    └── InteractionError
        ├── InteractionConfigError(ValueError)   a config field is invalid; names the field
        ├── BackendMissing(ImportError)          an optional SDK is missing; says what to install
        ├── ModelMissing(FileNotFoundError)      a model file or directory is absent; names the key
        ├── AudioError(ValueError)               audio that cannot be read (not WAV, bad format)
        ├── LlmError
        │   ├── LlmTimeout(TimeoutError)          the LLM did not answer within its time limit
        │   └── LlmOutputInvalid(ValueError)      the LLM's output failed validation
        └── TtsError(RuntimeError)               the text-to-speech worker failed
"""

from __future__ import annotations


class InteractionError(Exception):
    """Base of every error raised by :mod:`interaction`."""


class InteractionConfigError(InteractionError, ValueError):
    """A config field is invalid; the message names the field and the allowed values."""


class BackendMissing(InteractionError, ImportError):
    """An optional SDK (llama_cpp, pocketsphinx, vosk, pyttsx3) is not installed."""


class ModelMissing(InteractionError, FileNotFoundError):
    """A model file or directory is missing; the message names the config key."""


class AudioError(InteractionError, ValueError):
    """Audio that cannot be decoded (not a PCM WAV, empty, wrong sample width)."""


class LlmError(InteractionError):
    """The LLM backend failed."""


class LlmTimeout(LlmError, TimeoutError):
    """The LLM did not answer within its time limit."""


class LlmOutputInvalid(LlmError, ValueError):
    """The LLM's output is not valid JSON of the schema or names an unknown box."""


class TtsError(InteractionError, RuntimeError):
    """The text-to-speech worker failed or timed out."""
