"""WAV input for speech-to-text: reading, resampling to 16 kHz, and the silence gate.

Owns what "nothing to decode" means: audio longer than the configured limit,
or without a stretch of frames louder than the speech threshold, is not
decoded at all (so it can never become a motion intent).
"""

from __future__ import annotations

import io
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
#: RMS of the noise floor added before decoding (about -55 dBFS; 60 in int16 units).
NOISE_FLOOR_RMS = 60 / 32768


def read_wav(path: str | Path) -> tuple[npt.NDArray[np.float64], int]:
    """Mono samples in [-1, 1] and the sample rate of a WAV file; raises AudioError."""
    return decode_wav(Path(path).read_bytes(), str(path))


def decode_wav(data: bytes, name: str = "audio") -> tuple[npt.NDArray[np.float64], int]:
    """Mono samples in [-1, 1] and the sample rate of 16-bit PCM WAV bytes; raises AudioError."""
    try:
        with wave.open(io.BytesIO(data), "rb") as w:
            rate, width, channels, n = (
                w.getframerate(),
                w.getsampwidth(),
                w.getnchannels(),
                w.getnframes(),
            )
            raw = w.readframes(n)
    except (wave.Error, EOFError) as e:
        raise AudioError(f"{name}: not a PCM WAV file ({e})") from e
    if width != 2:
        raise AudioError(f"{name}: {8 * width}-bit audio; 16-bit PCM is needed")
    x = np.frombuffer(raw, dtype="<i2").astype(np.float64) / 32768.0
    if channels > 1:
        x = x.reshape(-1, channels).mean(axis=1)
    return x, rate


def resample(
    x: npt.NDArray[np.float64], rate: int, target: int = TARGET_RATE_HZ
) -> npt.NDArray[np.float64]:
    """Polyphase resampling (scipy ``resample_poly``, Kaiser-windowed low-pass).

    The earlier windowed-sinc + linear interpolation smeared the 22.05 kHz espeak-ng
    output; a rational polyphase filter is exact for 22050 -> 16000 (320/441).
    """
    if rate == target or len(x) == 0:
        return x
    from math import gcd

    try:
        from scipy.signal import resample_poly  # type: ignore[import-untyped, unused-ignore]
    except ImportError:  # scipy is not a declared dependency of the project
        return _resample_interp(x, rate, target)
    g = gcd(int(rate), int(target))
    out: npt.NDArray[np.float64] = resample_poly(x, target // g, int(rate) // g)
    return out


def _resample_interp(x: npt.NDArray[np.float64], rate: int, target: int) -> npt.NDArray[np.float64]:
    """Fallback without scipy: windowed-sinc low-pass and linear interpolation."""
    if rate > target:
        fc = 0.5 * target / rate * 0.94
        n = np.arange(-32, 33)
        h = np.sinc(2 * fc * n) * np.hamming(len(n))
        x = np.convolve(x, h / h.sum(), mode="same")
    m = int(len(x) * target / rate)
    t = np.arange(m) * (rate / target)
    out: npt.NDArray[np.float64] = np.interp(t, np.arange(len(x)), x)
    return out


def add_noise_floor(
    x: npt.NDArray[np.float64], rms: float = NOISE_FLOOR_RMS, seed: int = 0
) -> npt.NDArray[np.float64]:
    """Add a faint Gaussian noise floor (seeded, so a decode is reproducible).

    Synthetic audio has stretches of exact digital zeros; their log filter-bank
    energies are extreme and wreck the recogniser's features and cepstral mean
    (a microphone never gives zeros). The floor is far below the speech gate.
    """
    rng = np.random.default_rng(seed)
    out: npt.NDArray[np.float64] = x + rng.normal(0.0, rms, len(x))
    return out


def median_f0(
    x: npt.NDArray[np.float64], rate: int = TARGET_RATE_HZ, fmin: float = 60.0, fmax: float = 400.0
) -> float:
    """Median pitch (Hz) of the voiced 40 ms frames (normalised autocorrelation); 0 if none.

    Chooses the pitch group of the speech-to-text adaptation (low: most men, high: most
    women and children), so it only has to be right about which side of ~145 Hz a voice is.
    """
    n = int(0.04 * rate)
    hop = n // 2
    lo, hi = int(rate / fmax), int(rate / fmin)
    f0s = []
    for s in range(0, len(x) - n + 1, hop):
        fr = x[s : s + n] - x[s : s + n].mean()
        if float(fr @ fr) < 1e-6 * n:  # quieter than about -60 dBFS: not voiced
            continue
        ac = np.correlate(fr, fr, "full")[n - 1 :]
        ac = ac / (ac[0] + 1e-12)
        k = lo + int(np.argmax(ac[lo:hi]))
        if ac[k] > 0.5:
            f0s.append(rate / k)
    return float(np.median(f0s)) if f0s else 0.0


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
