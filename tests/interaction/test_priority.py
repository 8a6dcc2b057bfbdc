"""Background work (LLM, TTS, STT) runs at a lower CPU priority than the tree and STOP."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest

from interaction.llm import LlmParser, LlmWorker
from interaction.priority import BACKGROUND_NICE, lower_this_thread
from interaction.speech.tts import TtsWorker

pytestmark = pytest.mark.skipif(not hasattr(os, "setpriority"), reason="no per-thread nice")


def _nice_of(tid: int) -> int:
    return os.getpriority(os.PRIO_PROCESS, tid)


def test_lowering_a_worker_thread_leaves_the_calling_thread_at_its_priority() -> None:
    before = _nice_of(threading.get_native_id())
    seen: list[int] = []

    def work() -> None:
        lower_this_thread()
        seen.append(_nice_of(threading.get_native_id()))

    t = threading.Thread(target=work)
    t.start()
    t.join(timeout=5)
    assert seen == [max(before, BACKGROUND_NICE)]
    assert _nice_of(threading.get_native_id()) == before


def _worker_nice(_parser: LlmParser) -> int:
    return os.getpriority(os.PRIO_PROCESS, 0)


def test_the_llm_worker_process_runs_at_background_priority() -> None:
    # No model needed: the worker process reports its own nice value.
    before = _nice_of(threading.get_native_id())
    with LlmWorker() as worker:
        assert worker.submit(_worker_nice).result(30) >= BACKGROUND_NICE
    assert _nice_of(threading.get_native_id()) == before  # the caller keeps its own


def test_the_tts_worker_process_runs_at_background_priority(tmp_path: Path) -> None:
    with TtsWorker() as w:
        w.synthesize("ok", tmp_path / "ok.wav")  # the worker is up and has lowered itself
        assert w.pid is not None
        assert os.getpriority(os.PRIO_PROCESS, w.pid) >= BACKGROUND_NICE


def _own_nice() -> int:
    return os.getpriority(os.PRIO_PROCESS, 0)


def test_the_kiosks_speech_to_text_worker_runs_at_background_priority(tmp_path: Path) -> None:
    from interaction.speech.tts import synthesize
    from station.kiosk.config import StationConfig
    from station.kiosk.speech import KioskSpeech

    speech = KioskSpeech(StationConfig(log_dir=""))
    try:
        wav = synthesize("take box three", tmp_path / "in.wav").read_bytes()
        speech.transcribe(wav, [1, 2, 3])
        assert speech._stt is not None  # started by the first transcription
        assert speech._stt.submit(_own_nice).result(timeout=30) >= BACKGROUND_NICE
    finally:
        speech.close()
