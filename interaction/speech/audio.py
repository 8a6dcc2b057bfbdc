"""WAV input for speech-to-text: reading, resampling to 16 kHz, and the silence gate.

Owns what "nothing to decode" means: audio longer than the configured limit,
or without a stretch of frames louder than the speech threshold, is not
decoded at all (so it can never become a motion intent).
"""

from __future__ import annotations

import wave
from pathlib import Path

import numpy as np
import numpy.typing as npt

from interaction.errors import AudioError

TARGET_RATE_HZ = 16000
#: A 25 ms frame louder than this (dB full scale, RMS) counts as sound.
SPEECH_DBFS = -40.0
#: At least this much sound is needed to try decoding.
MIN_SPEECH_S = 0.15


def read_wav(path: str | Path) -> tuple[npt.NDArray[np.float64], int]:
    """Mono samples in [-1, 1] and the sample rate; raises AudioError."""
    try:
        with wave.open(str(path), "rb") as w:
            rate, width, channels, n = (
                w.getframerate(),
                w.getsampwidth(),
                w.getnchannels(),
                w.getnframes(),
            )
            raw = w.readframes(n)
    except (wave.Error, EOFError) as e:
        raise AudioError(f"{path}: not a PCM WAV file ({e})") from e
    if width != 2:
        raise AudioError(f"{path}: {8 * width}-bit audio; 16-bit PCM is needed")
    x = np.frombuffer(raw, dtype="<i2").astype(np.float64) / 32768.0
    if channels > 1:
        x = x.reshape(-1, channels).mean(axis=1)
    return x, rate


def resample(
    x: npt.NDArray[np.float64], rate: int, target: int = TARGET_RATE_HZ
) -> npt.NDArray[np.float64]:
    """Resample with a windowed-sinc low-pass (no aliasing) and linear interpolation."""
    if rate == target or len(x) == 0:
        return x
    if rate > target:
        fc = 0.5 * target / rate * 0.94
        n = np.arange(-32, 33)
        h = np.sinc(2 * fc * n) * np.hamming(len(n))
        x = np.convolve(x, h / h.sum(), mode="same")
    m = int(len(x) * target / rate)
    t = np.arange(m) * (rate / target)
    out: npt.NDArray[np.float64] = np.interp(t, np.arange(len(x)), x)
    return out


def speech_seconds(x: npt.NDArray[np.float64], rate: int) -> float:
    """Seconds of 25 ms frames louder than :data:`SPEECH_DBFS`."""
    frame = max(1, int(0.025 * rate))
    n = len(x) // frame
    if n == 0:
        return 0.0
    rms = np.sqrt(np.mean(x[: n * frame].reshape(n, frame) ** 2, axis=1) + 1e-20)
    loud = 20 * np.log10(rms) > SPEECH_DBFS
    return float(loud.sum()) * frame / rate


def to_pcm16(x: npt.NDArray[np.float64]) -> bytes:
    return (np.clip(x, -1.0, 1.0) * 32767).astype("<i2").tobytes()


def write_wav(path: str | Path, x: npt.NDArray[np.float64], rate: int) -> Path:
    """Write mono 16-bit PCM."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with wave.open(str(p), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(to_pcm16(x))
    return p
