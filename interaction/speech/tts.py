"""Text-to-speech with pyttsx3 (espeak-ng) to WAV, in its own worker process.

Owns :class:`TtsWorker`: a child process running :mod:`interaction.speech._tts_worker`
that keeps one pyttsx3 engine and answers one JSON line per request. A separate
process because pyttsx3 prints to stdout ("Audio saved to ..."), its
``runAndWait`` can hang when driven from threads, and ``say()`` after
``save_to_file`` overwrites the file instead of playing: the worker only ever
calls ``save_to_file``. A hung request is killed at its timeout.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from interaction.errors import InteractionConfigError, TtsError


@dataclass(frozen=True, kw_only=True)
class TtsConfig:
    """TTS settings: espeak-ng voice id, speaking rate (words/min), per-request timeout."""

    voice: str = "gmw/en-us"
    rate_wpm: int = 150
    timeout_s: float = 20.0

    def __post_init__(self) -> None:
        if not 80 <= self.rate_wpm <= 400:
            raise InteractionConfigError(f"tts.rate_wpm must be within 80-400, got {self.rate_wpm}")
        if not self.timeout_s > 0:
            raise InteractionConfigError(f"tts.timeout_s must be > 0, got {self.timeout_s}")
        if not self.voice:
            raise InteractionConfigError("tts.voice must be a non-empty espeak-ng voice id")


class TtsWorker:
    """A pyttsx3 worker process; ``synthesize`` writes a WAV file and returns its path."""

    def __init__(self, config: TtsConfig | None = None) -> None:
        self.config = config or TtsConfig()
        self._proc: subprocess.Popen[str] | None = None

    def start(self) -> None:
        if self._proc is not None and self._proc.poll() is None:
            return
        self._proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "interaction.speech._tts_worker",
                json.dumps(
                    {
                        "voice": self.config.voice,
                        "rate": self.config.rate_wpm,
                        # the worker's wait starts after runAndWait returns (usually at
                        # once): it gives up before we do, so it can say why
                        "wait_s": 0.8 * self.config.timeout_s,
                    }
                ),
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )

    @property
    def pid(self) -> int | None:
        """The worker process's id (None before it starts)."""
        return None if self._proc is None else self._proc.pid

    def synthesize(self, text: str, wav: str | Path) -> Path:
        """Speak ``text`` into ``wav`` (16-bit mono PCM); raises TtsError."""
        out = Path(wav)
        out.parent.mkdir(parents=True, exist_ok=True)
        self.start()
        proc = self._proc
        if proc is None or proc.stdin is None or proc.stdout is None:
            raise TtsError("the TTS worker did not start")
        try:
            proc.stdin.write(json.dumps({"text": text, "wav": str(out.resolve())}) + "\n")
            proc.stdin.flush()
        except BrokenPipeError as e:
            raise TtsError(f"the TTS worker died: {self._stderr()}") from e
        reply = _readline(proc.stdout, self.config.timeout_s)
        if reply is None:
            self.close()
            raise TtsError(f"the TTS worker did not answer within {self.config.timeout_s} s")
        try:
            data: dict[str, Any] = json.loads(reply)
        except json.JSONDecodeError as e:
            raise TtsError(f"the TTS worker said {reply[:200]!r} ({self._stderr()})") from e
        if not data.get("ok"):
            # A synthesis that did not finish may still write its audio later, into
            # whatever file the next request names: the next request gets a fresh worker.
            self.close()
            raise TtsError(f"text-to-speech failed: {data.get('error')}")
        return out

    def _stderr(self) -> str:
        if self._proc is None or self._proc.poll() is None or self._proc.stderr is None:
            return ""
        return self._proc.stderr.read()[-500:]

    def close(self) -> None:
        p, self._proc = self._proc, None
        if p is None:
            return
        if p.poll() is None:
            try:
                if p.stdin is not None:
                    p.stdin.close()
                p.wait(timeout=2.0)
            except (subprocess.TimeoutExpired, BrokenPipeError):
                p.kill()
                p.wait()
        for stream in (p.stdout, p.stderr):
            if stream is not None:
                stream.close()

    def __enter__(self) -> TtsWorker:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _readline(stream: IO[str], timeout_s: float) -> str | None:
    result: list[str] = []

    def read() -> None:
        result.append(stream.readline())

    t = threading.Thread(target=read, daemon=True)
    t.start()
    t.join(timeout_s)
    if t.is_alive() or not result or not result[0]:
        return None
    return result[0]


def synthesize(text: str, wav: str | Path, config: TtsConfig | None = None) -> Path:
    """One-shot: start a worker, write ``wav``, stop the worker."""
    with TtsWorker(config) as w:
        return w.synthesize(text, wav)
