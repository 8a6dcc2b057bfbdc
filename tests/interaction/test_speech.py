"""Speech: real espeak-ng (pyttsx3 worker) -> real pocketsphinx, and rejection of junk."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from interaction.errors import InteractionConfigError, ModelMissing, TtsError
from interaction.speech.audio import median_f0, read_wav, write_wav
from interaction.speech.stt import PocketsphinxStt, SttConfig, VoskStt, command_jsgf
from interaction.speech.tts import TtsConfig, TtsWorker

PHRASES = [
    "take box three",
    "stop",
    "clear the shelf",
    "the small blue box",
    "third from the left",
    "what are you doing",
    "hold box seven",
    "cancel",
]


@pytest.fixture(scope="module")
def stt() -> PocketsphinxStt:
    return PocketsphinxStt(box_ids=range(1, 13))


def test_round_trip_of_command_phrases(stt: PocketsphinxStt, tmp_path: Path) -> None:
    heard = []
    with TtsWorker() as tts:
        for i, text in enumerate(PHRASES):
            x, rate = read_wav(tts.synthesize(text, tmp_path / f"{i}.wav"))
            heard.append(stt.transcribe(x, rate).text)
    exact = sum(h == p for h, p in zip(heard, PHRASES, strict=True))
    assert exact >= len(PHRASES) - 1, list(zip(PHRASES, heard, strict=True))


def test_stop_is_understood_as_the_first_words_a_fresh_recogniser_hears(tmp_path: Path) -> None:
    """The strict word insertion penalty found no end of the grammar for a first "stop"
    (the cepstral mean not yet adapted); the fallback decoder hears it."""
    with TtsWorker() as tts:
        x, rate = read_wav(tts.synthesize("stop", tmp_path / "stop.wav"))
    assert PocketsphinxStt(box_ids=range(1, 13)).transcribe(x, rate).text == "stop"


def test_word_insertion_penalty_out_of_range_is_a_config_error() -> None:
    with pytest.raises(InteractionConfigError, match="word_insertion_penalty"):
        SttConfig(word_insertion_penalty=0)


@pytest.mark.parametrize("prob", [0.0, 1.0, -0.1])
def test_silence_prob_out_of_range_is_a_config_error(prob: float) -> None:
    with pytest.raises(InteractionConfigError, match=r"stt\.silence_prob"):
        SttConfig(silence_prob=prob)


@pytest.mark.parametrize("kind", ["silence", "noise", "hum", "too long"])
def test_junk_audio_is_nothing_understood(stt: PocketsphinxStt, kind: str) -> None:
    rng = np.random.default_rng(1)
    rate = 16000
    sig = {
        "silence": np.zeros(rate),
        "noise": rng.normal(0, 0.1, 2 * rate),
        "hum": 0.2 * np.sin(2 * np.pi * 50 * np.arange(2 * rate) / rate),
        "too long": rng.normal(0, 0.1, 30 * rate),
    }[kind]
    tr = stt.transcribe(sig, rate)
    assert not tr.understood
    assert tr.text is None


def test_out_of_vocabulary_speech_is_not_a_command(stt: PocketsphinxStt, tmp_path: Path) -> None:
    with TtsWorker() as tts:
        x, rate = read_wav(tts.synthesize("the weather is lovely today", tmp_path / "w.wav"))
    assert not stt.transcribe(x, rate).understood


def test_long_out_of_vocabulary_speech_is_not_a_command(
    stt: PocketsphinxStt, tmp_path: Path
) -> None:
    """Over ``lattice_max_s`` the search skips the lattice pass (seconds on such audio)."""
    text = (
        "my brother works at the hospital downtown and every morning he takes the early "
        "train past the river where the children play football"
    )
    with TtsWorker() as tts:
        x, rate = read_wav(tts.synthesize(text, tmp_path / "long.wav"))
    assert len(x) / rate > stt.config.lattice_max_s
    tr = stt.transcribe(x, rate)
    assert not tr.understood
    assert tr.text is None


def test_the_search_without_lattice_still_hears_a_command(tmp_path: Path) -> None:
    with TtsWorker() as tts:
        x, rate = read_wav(tts.synthesize("take box three", tmp_path / "t.wav"))
    quick = PocketsphinxStt(SttConfig(lattice_max_s=0.1), box_ids=range(1, 13))
    assert quick.transcribe(x, rate).text == "take box three"


@pytest.mark.parametrize("seconds", [0.0, -1.0])
def test_a_lattice_limit_not_above_zero_is_a_config_error(seconds: float) -> None:
    with pytest.raises(InteractionConfigError, match=r"stt\.lattice_max_s"):
        SttConfig(lattice_max_s=seconds)


def test_a_short_audio_limit_still_makes_a_valid_config() -> None:
    """Found in review: max_audio_s under the lattice limit was refused."""
    assert SttConfig(max_audio_s=4.0).max_audio_s == 4.0


def test_a_fresh_tts_worker_writes_a_long_sentence_whole(tmp_path: Path) -> None:
    """pyttsx3's espeak driver can return before it has written the file (13 of 20 fresh
    engines on a busy machine did); the worker waits for the end of the utterance."""
    text = (
        "I will take box three first and then box five, because box five rests on box "
        "three and would slide off when box three leaves the shelf."
    )
    lengths = []
    for i in range(3):
        with TtsWorker() as tts:
            x, rate = read_wav(tts.synthesize(text, tmp_path / f"{i}.wav"))
        lengths.append(len(x) / rate)
    assert min(lengths) > 5.0
    assert max(lengths) - min(lengths) < 0.01  # the same audio every time, all of it


def test_after_a_failed_synthesis_the_next_one_gets_a_fresh_worker(tmp_path: Path) -> None:
    (tmp_path / "a dir.wav").mkdir()  # the worker cannot write a file there
    with TtsWorker() as tts:
        with pytest.raises(TtsError, match="text-to-speech failed"):
            tts.synthesize("take box three", tmp_path / "a dir.wav")
        x, rate = read_wav(tts.synthesize("take box three", tmp_path / "ok.wav"))
    assert len(x) / rate > 0.5


def test_tts_worker_keeps_pyttsx3_prints_off_our_stdout(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    with TtsWorker() as tts:
        tts.synthesize("stop", tmp_path / "a.wav")
        tts.synthesize("resume", tmp_path / "b.wav")
    assert capfd.readouterr().out == ""
    assert (tmp_path / "a.wav").stat().st_size > 1000
    assert (tmp_path / "b.wav").stat().st_size > 1000


def test_vosk_without_model_dir_names_the_config_key(tmp_path: Path) -> None:
    with pytest.raises(ModelMissing, match=r"stt\.vosk_model_dir"):
        VoskStt(SttConfig(backend="vosk"))
    with pytest.raises(ModelMissing, match=r"stt\.vosk_model_dir"):
        VoskStt(SttConfig(backend="vosk", vosk_model_dir=tmp_path / "nope"))


def test_grammar_holds_the_scene_ids() -> None:
    g = command_jsgf([3, 21])
    assert "three" in g
    assert "twenty one" in g
    assert "<garbage>" in g


def test_write_then_read_wav_round_trips(tmp_path: Path) -> None:
    x = 0.5 * np.sin(np.arange(1600) / 10)
    y, rate = read_wav(write_wav(tmp_path / "s.wav", x, 16000))
    assert rate == 16000
    assert np.allclose(x, y, atol=1e-4)


def test_resampling_22050_to_16000_keeps_a_tone() -> None:
    from interaction.speech.audio import resample

    t = np.arange(22050) / 22050
    y = resample(0.5 * np.sin(2 * np.pi * 1000 * t), 22050)
    assert len(y) == 16000
    spectrum = np.abs(np.fft.rfft(y[1000:-1000] * np.hanning(14000)))
    assert abs(np.argmax(spectrum) * 16000 / 14000 - 1000) < 5
    assert abs(np.sqrt(np.mean(y[1000:-1000] ** 2)) - 0.5 / np.sqrt(2)) < 0.01


def test_the_noise_floor_stays_below_the_speech_gate() -> None:
    from interaction.speech.audio import add_noise_floor, speech_seconds

    assert speech_seconds(add_noise_floor(np.zeros(32000)), 16000) == 0.0


@pytest.mark.parametrize("f0_hz", [100.0, 130.0, 200.0, 260.0])
def test_median_pitch_of_a_voiced_tone(f0_hz: float) -> None:
    t = np.arange(int(1.0 * 16000)) / 16000
    # A buzz with harmonics, like a voice, not a pure sine.
    x = sum(0.2 / k * np.sin(2 * np.pi * k * f0_hz * t) for k in range(1, 6))
    assert median_f0(np.asarray(x), 16000) == pytest.approx(f0_hz, rel=0.03)


def test_silence_has_no_pitch() -> None:
    assert median_f0(np.zeros(16000), 16000) == 0.0


def test_a_high_voice_is_decoded_with_the_high_pitch_adaptation(tmp_path: Path) -> None:
    with TtsWorker(TtsConfig(voice="gmw/en-us+f3", rate_wpm=170)) as tts:
        x, rate = read_wav(tts.synthesize("clear the shelf", tmp_path / "high.wav"))
    with TtsWorker(TtsConfig(voice="gmw/en-us", rate_wpm=150)) as tts:
        y, rate_y = read_wav(tts.synthesize("clear the shelf", tmp_path / "low.wav"))
    stt = PocketsphinxStt(box_ids=range(1, 13))
    assert stt.pitch_group(x, rate) == "high"
    assert stt.pitch_group(y, rate_y) == "low"
    assert stt.transcribe(x, rate).text == "clear the shelf"


def test_without_adaptation_the_plain_model_decodes(tmp_path: Path) -> None:
    stt = PocketsphinxStt(SttConfig(adaptation="none"), box_ids=range(1, 13))
    with TtsWorker() as tts:
        x, rate = read_wav(tts.synthesize("clear the shelf", tmp_path / "plain.wav"))
    assert stt.pitch_group(x, rate) == "none"
    assert stt.transcribe(x, rate).text == "clear the shelf"


def test_unknown_adaptation_is_a_config_error() -> None:
    with pytest.raises(InteractionConfigError, match=r"stt\.adaptation"):
        SttConfig(adaptation="vtln")  # type: ignore[arg-type]
