"""Speech at the kiosk: the robot's sentences as WAV (TTS), the microphone's WAV as text (STT).

TTS runs in :class:`interaction.speech.tts.TtsWorker` (pyttsx3 in its own process)
fed by one thread, so a long synthesis never holds the web server or the tree.
The newest :data:`KEEP` clips are kept in memory by dialogue sequence number.
STT runs in one spawned worker process (pocketsphinx holds the GIL while it
decodes: in the server process a decode delays the STOP request by up to half a
second); the recogniser is created there on first use (pocketsphinx with the
command grammar for the boxes seen, or vosk) and kept while the boxes are the same.
"""

from __future__ import annotations

import multiprocessing
import queue
import tempfile
import threading
from collections import OrderedDict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from interaction.errors import AudioError, InteractionError
from interaction.priority import lower_this_thread
from interaction.speech import audio
from interaction.speech.stt import SpeechToText, Transcript, create_stt
from interaction.speech.stt import SttConfig as InteractionStt
from interaction.speech.tts import TtsConfig as InteractionTts
from interaction.speech.tts import TtsWorker
from station.kiosk.config import StationConfig

KEEP = 20


class SpeechError(ValueError):
    """Audio that cannot be decoded, or speech switched off."""


def decode_wav(data: bytes) -> tuple[np.ndarray, int]:
    """Mono samples in [-1, 1] and the rate of a 16-bit PCM WAV; raises SpeechError."""
    try:
        return audio.decode_wav(data, "the recording")
    except AudioError as e:
        raise SpeechError(str(e)) from e


_WORKER_STT: dict[tuple[str, str, tuple[int, ...] | None], SpeechToText] = {}


def _transcribe(
    backend: str, model_dir: str, box_ids: tuple[int, ...] | None, wav: bytes
) -> Transcript:
    """In the STT worker process: decode the WAV with a cached recogniser."""
    x, rate = decode_wav(wav)
    key = (backend, model_dir, box_ids)
    stt = _WORKER_STT.get(key)
    if stt is None:
        _WORKER_STT.clear()
        stt = create_stt(
            InteractionStt(
                backend="vosk" if backend == "vosk" else "pocketsphinx",
                vosk_model_dir=Path(model_dir) if model_dir else None,
            ),
            box_ids=list(box_ids) if box_ids is not None else None,
        )
        _WORKER_STT[key] = stt
        # A fresh pocketsphinx decoder misses the first utterance of microphone audio
        # (its cepstral mean starts from defaults; measured: "not a command", then the
        # same audio decodes right), so it hears the first clip once before answering.
        stt.transcribe(x, rate)
    return stt.transcribe(x, rate)


class KioskSpeech:
    def __init__(self, config: StationConfig) -> None:
        self.config = config
        self._clips: OrderedDict[int, bytes] = OrderedDict()
        self._lock = threading.Lock()
        self._stt: ProcessPoolExecutor | None = None
        self._stt_lock = threading.Lock()
        self._queue: queue.Queue[tuple[int, str] | None] = queue.Queue()
        self._thread: threading.Thread | None = None
        self._dir = tempfile.TemporaryDirectory(prefix="shelfmate-kiosk-tts-")
        self.tts_error: str | None = None

    # --- TTS ------------------------------------------------------------------------
    def start(self) -> None:
        if self.config.tts.enabled:
            self._thread = threading.Thread(target=self._tts_main, name="kiosk-tts", daemon=True)
            self._thread.start()

    def say(self, seq: int, text: str) -> None:
        """Queue a sentence of the robot (thread-safe, returns at once)."""
        if self._thread is not None:
            self._queue.put((seq, text))

    def clip(self, seq: int) -> bytes | None:
        with self._lock:
            return self._clips.get(seq)

    def ready(self) -> list[int]:
        with self._lock:
            return list(self._clips)

    def _tts_main(self) -> None:
        try:
            worker = TtsWorker(InteractionTts(voice=self.config.tts.voice))
            worker.start()
        except (InteractionError, OSError) as e:
            self.tts_error = str(e)
            return
        with worker:
            while (item := self._queue.get()) is not None:
                seq, text = item
                path = Path(self._dir.name) / f"{seq}.wav"
                try:
                    worker.synthesize(text, path)
                    data = path.read_bytes()
                    path.unlink(missing_ok=True)
                except (InteractionError, OSError) as e:
                    self.tts_error = str(e)
                    continue
                with self._lock:
                    self._clips[seq] = data
                    while len(self._clips) > KEEP:
                        self._clips.popitem(last=False)

    # --- STT ------------------------------------------------------------------------
    def transcribe(self, wav: bytes, box_ids: list[int] | None) -> Transcript:
        """Text of a 16-bit PCM WAV (any rate); raises SpeechError or InteractionError."""
        if self.config.stt.backend == "off":
            raise SpeechError("speech input is switched off (stt.backend = 'off')")
        decode_wav(wav)  # bad audio is refused here, before the worker
        with self._stt_lock:
            if self._stt is None:
                self._stt = ProcessPoolExecutor(
                    max_workers=1,
                    mp_context=multiprocessing.get_context("spawn"),
                    initializer=lower_this_thread,  # decoding must not delay STOP
                )
            pool = self._stt
        cfg = self.config.stt
        # The grammar's default ids (1-40) cover most shelves; a new decoder (and its
        # warm-up) only when a box id goes past them.
        top = max(box_ids) if box_ids else 0
        ids = tuple(range(1, top + 1)) if top > 40 else None
        return pool.submit(_transcribe, cfg.backend, cfg.model_dir, ids, wav).result(timeout=60)

    def close(self) -> None:
        if self._stt is not None:
            self._stt.shutdown(wait=True, cancel_futures=True)
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join(timeout=10)
        self._dir.cleanup()
