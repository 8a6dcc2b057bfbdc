"""Speech-to-text behind one interface: pocketsphinx (default, JSGF grammar) and vosk.

Owns the command grammar spoken to the robot (:func:`command_jsgf`, generated
from the command vocabulary and the current box ids) and the rejection of what
is not a command: audio that is too long or silent is not decoded, and the
grammar has a garbage loop of short filler words, so speech outside the
vocabulary decodes to garbage words and is reported as not understood.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np
import numpy.typing as npt

from core.scene import COLORS
from interaction.errors import BackendMissing, InteractionConfigError, ModelMissing
from interaction.speech.audio import (
    TARGET_RATE_HZ,
    add_noise_floor,
    median_f0,
    read_wav,
    resample,
    speech_seconds,
)

NUMBER_WORDS = [
    "zero",
    "one",
    "two",
    "three",
    "four",
    "five",
    "six",
    "seven",
    "eight",
    "nine",
    "ten",
    "eleven",
    "twelve",
    "thirteen",
    "fourteen",
    "fifteen",
    "sixteen",
    "seventeen",
    "eighteen",
    "nineteen",
    "twenty",
]
ORDINAL_WORDS = ("first", "second", "third", "fourth", "fifth", "sixth")
#: Short words the garbage loop is made of; none is a command word.
GARBAGE_WORDS = [
    "ah",
    "oh",
    "uh",
    "eh",
    "um",
    "it",
    "is",
    "in",
    "at",
    "as",
    "so",
    "we",
    "me",
    "be",
    "see",
    "say",
    "day",
    "way",
    "my",
    "how",
    "all",
    "far",
    "car",
    "fun",
    "sun",
    "man",
    "ship",
    "shoe",
    "zoo",
    "thin",
    "kill",
    "will",
    "look",
    "good",
    "put",
]

#: pocketsphinx's own word insertion penalty (``wip``).
DEFAULT_WIP = 0.65

_ADAPT_DIR = Path(__file__).with_name("adapt")
#: Pitch-group acoustic adaptation: a voice whose median pitch is below
#: :data:`PITCH_SPLIT_HZ` is decoded with the "low" settings, else with the "high" ones.
#: Each group has a vocal-tract-length warp (``inverse_linear``; the maximum-likelihood
#: warp of its enrolment speech) and a global MLLR mean transform estimated at that
#: warp (sphinxtrain ``bw`` + ``mllr_solve``, 50 phonetically balanced sentences x 8
#: espeak-ng voices per group, none of them a voice of ``eval speech``; see
#: ``adapt/README``).
PITCH_SPLIT_HZ = 145.0
PITCH_GROUPS: dict[str, dict[str, str]] = {
    "low": {"warp_params": "1.1", "mllr": "mllr_low_pitch.txt"},
    "high": {"warp_params": "1.2", "mllr": "mllr_high_pitch.txt"},
}

#: Phrases of the spoken command vocabulary (the round-trip set uses these forms).
FIXED_COMMANDS = (
    "stop",
    "halt",
    "wait",
    "resume",
    "continue",
    "cancel",
    "never mind",
    "help",
    "yes",
    "no",
    "clear the shelf",
    "what are you doing",
    "why that order",
    "what should i do",
)


def number_word(n: int) -> str:
    """Box ids as spoken words (1-59)."""
    if n < len(NUMBER_WORDS):
        return NUMBER_WORDS[n]
    tens = {2: "twenty", 3: "thirty", 4: "forty", 5: "fifty"}[n // 10]
    return tens if n % 10 == 0 else f"{tens} {NUMBER_WORDS[n % 10]}"


def command_jsgf(box_ids: Sequence[int]) -> str:
    """The JSGF grammar of spoken commands for a scene with these box ids."""
    nums = " | ".join(sorted({number_word(i) for i in box_ids if 0 < i < 60})) or "one"
    colours = " | ".join(COLORS)
    fixed = " | ".join(FIXED_COMMANDS)
    ords = " | ".join(ORDINAL_WORDS)
    return f"""#JSGF V1.0;
grammar shelfmate;
public <utterance> = <command> | <garbage>;
<command> = [please] <request> [please];
<request> = {fixed} | <act> <ref> | <ref>;
<act> = take | grab | pick up | remove | hold | steady | stabilize;
<ref> = box <num> | number <num> | the <desc> (box | one) [<rel> <anchor>]
      | the [<desc>] (box | one) <rel> <anchor>
      | (this | that) (one | box) | <ord> [box] from the (left | right)
      | the (top | bottom) one | the one on the (left | right);
<anchor> = box <num> | the <colour> (box | one);
<rel> = on top of | under | next to | left of | right of;
<desc> = <size> | <colour> | <size> <colour> | <pos> | <pos> <colour> | <pos> <pos>;
<size> = small | medium | large | biggest | smallest;
<pos> = top | bottom | left | right | middle | highest | lowest;
<colour> = {colours};
<ord> = {ords};
<num> = {nums};
<garbage> = <gw>+;
<gw> = {" | ".join(GARBAGE_WORDS)};
"""


def phrase_list(box_ids: Sequence[int]) -> list[str]:
    """The vocabulary as a vosk phrase list (every command word, plus "[unk]")."""
    words: set[str] = set()
    for phrase in FIXED_COMMANDS:
        words.update(phrase.split())
    for n in box_ids:
        words.update(number_word(n).split())
    words.update(COLORS)
    words.update(ORDINAL_WORDS)
    words.update(
        [
            "take",
            "grab",
            "pick",
            "up",
            "remove",
            "hold",
            "steady",
            "stabilize",
            "box",
            "number",
            "the",
            "this",
            "that",
            "one",
            "from",
            "left",
            "right",
            "top",
            "bottom",
            "middle",
            "highest",
            "lowest",
            "on",
            "of",
            "under",
            "next",
            "to",
            "small",
            "medium",
            "large",
            "biggest",
            "smallest",
            "please",
        ]
    )
    return [*sorted(words), "[unk]"]


@dataclass(frozen=True, kw_only=True)
class SttConfig:
    """Speech-to-text settings.

    Attributes:
        backend: "pocketsphinx" (default) or "vosk".
        vosk_model_dir: the vosk model directory (config key ``stt.vosk_model_dir``).
        max_audio_s: longer audio is not decoded ("nothing understood").
        min_speech_s: less loud audio than this is silence.
        box_ids: the ids in the grammar when no scene is given.
        max_hmm_per_frame: pocketsphinx search bound (``maxhmmpf``); lower is faster.
        word_insertion_penalty: pocketsphinx ``wip`` (default there 0.65). A grammar
            path with more words pays more: 1e-3 keeps a short command ("help",
            "cancel") from being taken for a run of garbage words and "seven" from
            being heard as "two please" (round trip measured in docs/interaction.md).
        adaptation: "pitch" (default) decodes with the pitch group's warp and MLLR
            transform (:data:`PITCH_GROUPS`); "none" with the plain en-us model.
        silence_prob: pocketsphinx ``silprob`` (default there 0.005), the probability of
            the optional silence at each grammar state. With 0.005 a pause seems to come
            out as a word ("continue" heard as "continue please"). 0.05: round trip
            110 -> 111 / 116 on the eval voices, 445 -> 447 / 464 on eight other voices
            (none lost), WER on pocketsphinx's real test speech 24 % -> 22 %; 0.02 about
            as good, 0.1 worse.
        lattice_max_s: longer audio is decoded without pocketsphinx's ``bestpath``
            lattice pass, which took 9-11 s on 8-9 s of out-of-vocabulary speech (the
            garbage loop makes a huge lattice). Commands take under 4 s to say; without
            the pass the round trip on them would drop 111 -> 107 of 116.
    """

    backend: Literal["pocketsphinx", "vosk"] = "pocketsphinx"
    vosk_model_dir: Path | None = None
    max_audio_s: float = 10.0
    min_speech_s: float = 0.15
    box_ids: tuple[int, ...] = field(default_factory=lambda: tuple(range(1, 41)))
    max_hmm_per_frame: int = 3000
    word_insertion_penalty: float = 1e-3
    adaptation: Literal["pitch", "none"] = "pitch"
    silence_prob: float = 0.05
    lattice_max_s: float = 5.0

    def __post_init__(self) -> None:
        if self.backend not in ("pocketsphinx", "vosk"):
            raise InteractionConfigError(
                f"stt.backend must be 'pocketsphinx' or 'vosk', got {self.backend!r}"
            )
        if not self.max_audio_s > 0:
            raise InteractionConfigError(f"stt.max_audio_s must be > 0, got {self.max_audio_s}")
        if self.min_speech_s < 0:
            raise InteractionConfigError(f"stt.min_speech_s must be >= 0, got {self.min_speech_s}")
        if self.adaptation not in ("pitch", "none"):
            raise InteractionConfigError(
                f"stt.adaptation must be 'pitch' or 'none', got {self.adaptation!r}"
            )
        if not 0 < self.word_insertion_penalty <= 1:
            raise InteractionConfigError(
                "stt.word_insertion_penalty must be within (0, 1], "
                f"got {self.word_insertion_penalty}"
            )
        if not self.lattice_max_s > 0:  # above max_audio_s it is simply never reached
            raise InteractionConfigError(f"stt.lattice_max_s must be > 0, got {self.lattice_max_s}")
        if not 0 < self.silence_prob < 1:
            raise InteractionConfigError(
                f"stt.silence_prob must be within (0, 1), got {self.silence_prob}"
            )


@dataclass(frozen=True, kw_only=True)
class Transcript:
    """What was heard: ``text`` only when ``understood``; ``reason`` otherwise."""

    text: str | None
    understood: bool
    reason: str
    audio_s: float
    decode_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "text": self.text,
            "understood": self.understood,
            "reason": self.reason,
            "audio_s": round(self.audio_s, 3),
            "decode_s": round(self.decode_s, 3),
        }


class SpeechToText(Protocol):
    """A speech-to-text backend."""

    def transcribe(self, samples: npt.NDArray[np.float64], rate: int) -> Transcript: ...


class _Gate:
    def __init__(self, config: SttConfig) -> None:
        self.config = config

    def gate(self, x: npt.NDArray[np.float64], rate: int) -> Transcript | None:
        dur = len(x) / rate if rate else 0.0
        if dur > self.config.max_audio_s:
            return Transcript(text=None, understood=False, reason="too long", audio_s=dur)
        if dur == 0 or speech_seconds(x, rate) < self.config.min_speech_s:
            return Transcript(text=None, understood=False, reason="silence", audio_s=dur)
        return None


class PocketsphinxStt(_Gate):
    """pocketsphinx 5 with the shipped en-us model and the command JSGF grammar."""

    def __init__(self, config: SttConfig | None = None, box_ids: Sequence[int] | None = None):
        super().__init__(config or SttConfig())
        self.box_ids = tuple(box_ids) if box_ids is not None else self.config.box_ids
        try:
            import pocketsphinx
        except ImportError as e:
            raise BackendMissing("the pocketsphinx backend needs: pip install pocketsphinx") from e
        # maxhmmpf bounds the search per frame: the garbage loop otherwise makes long
        # out-of-vocabulary speech take seconds to decode. The second decoder, with
        # pocketsphinx's own word insertion penalty, is asked only when the first
        # reaches no end of the grammar (a first utterance, before the cepstral mean
        # has adapted, can end that way: "stop" did). One such pair per pitch group.
        self._pocketsphinx = pocketsphinx
        self._groups = PITCH_GROUPS if self.config.adaptation == "pitch" else {"none": {}}
        self._wips = tuple(dict.fromkeys((self.config.word_insertion_penalty, DEFAULT_WIP)))
        self._decoders: dict[tuple[str, bool], list[Any]] = {}
        for g in self._groups:  # built now, not on the first utterance
            self._decoders_for(g, long=False)

    def _decoders_for(self, group: str, *, long: bool) -> list[Any]:
        """The decoders of a pitch group; for long audio (built on first use) without the
        lattice pass, which takes seconds on long out-of-vocabulary speech."""
        key = (group, long)
        if key not in self._decoders:
            self._decoders[key] = [
                self._decoder_with(wip, self._groups[group], bestpath=not long)
                for wip in self._wips
            ]
        return self._decoders[key]

    def _decoder_with(self, wip: float, adapt: dict[str, str], *, bestpath: bool) -> Any:
        extra: dict[str, str] = {}
        if adapt:
            extra = {
                "warp_type": "inverse_linear",
                "warp_params": adapt["warp_params"],
                "mllr": str(_ADAPT_DIR / adapt["mllr"]),
            }
        d = self._pocketsphinx.Decoder(
            lm=None,
            loglevel="FATAL",
            maxhmmpf=self.config.max_hmm_per_frame,
            wip=wip,
            silprob=self.config.silence_prob,
            bestpath=bestpath,
            **extra,
        )
        d.add_jsgf_string("commands", command_jsgf(self.box_ids))
        d.activate_search("commands")
        return d

    def pitch_group(self, samples: npt.NDArray[np.float64], rate: int) -> str:
        """The adaptation group a recording is decoded with ("low", "high" or "none")."""
        return self._group(add_noise_floor(resample(samples, rate)))  # as transcribe does

    def _group(self, x: npt.NDArray[np.float64]) -> str:
        if self.config.adaptation != "pitch":
            return "none"
        return "high" if median_f0(x, TARGET_RATE_HZ) >= PITCH_SPLIT_HZ else "low"

    def transcribe(self, samples: npt.NDArray[np.float64], rate: int) -> Transcript:
        """Decode; garbage, silence and too-long audio come back not understood."""
        gated = self.gate(samples, rate)
        if gated is not None:
            return gated
        t0 = time.perf_counter()
        x = add_noise_floor(resample(samples, rate))
        pcm = (np.clip(x, -1, 1) * 32767).astype("<i2")
        text = ""
        long = len(samples) / rate > self.config.lattice_max_s
        for d in self._decoders_for(self._group(x), long=long):
            d.start_utt()
            # full_utt=False: with True, pocketsphinx 5 finds no final state on whole buffers.
            for k in range(0, len(pcm), 4096):
                d.process_raw(pcm[k : k + 4096].tobytes(), False, False)
            d.end_utt()
            hyp = d.hyp()
            text = hyp.hypstr.strip() if hyp is not None else ""
            # With no final state reached, pocketsphinx returns the best partial path
            # ("please what", "the one on the"): only a sentence of the grammar counts.
            if text and d.get_fsg("commands").accept(text):
                break
            text = ""
        dt = time.perf_counter() - t0
        dur = len(samples) / rate
        if not text:
            return Transcript(
                text=None, understood=False, reason="no match", audio_s=dur, decode_s=dt
            )
        if any(w in GARBAGE_WORDS for w in text.split()):
            return Transcript(
                text=None, understood=False, reason="not a command", audio_s=dur, decode_s=dt
            )
        return Transcript(text=text, understood=True, reason="ok", audio_s=dur, decode_s=dt)


class VoskStt(_Gate):
    """vosk (Kaldi) with a model directory from config and the command phrase list."""

    def __init__(self, config: SttConfig, box_ids: Sequence[int] | None = None):
        super().__init__(config)
        d = config.vosk_model_dir
        if d is None:
            raise ModelMissing(
                "stt.vosk_model_dir is not set: the vosk backend needs a model directory "
                "(no English vosk model ships on PyPI; use backend 'pocketsphinx')"
            )
        if not Path(d).is_dir():
            raise ModelMissing(f"stt.vosk_model_dir: no vosk model directory at {d}")
        try:
            import vosk
        except ImportError as e:
            raise BackendMissing("the vosk backend needs: pip install vosk") from e
        vosk.SetLogLevel(-1)
        self.box_ids = tuple(box_ids) if box_ids is not None else config.box_ids
        self._model = vosk.Model(str(d))
        self._phrases = json.dumps(phrase_list(self.box_ids))
        self._vosk = vosk

    def transcribe(self, samples: npt.NDArray[np.float64], rate: int) -> Transcript:
        gated = self.gate(samples, rate)
        if gated is not None:
            return gated
        t0 = time.perf_counter()
        rec = self._vosk.KaldiRecognizer(self._model, TARGET_RATE_HZ, self._phrases)
        pcm = (np.clip(resample(samples, rate), -1, 1) * 32767).astype("<i2").tobytes()
        rec.AcceptWaveform(pcm)
        text = str(json.loads(rec.FinalResult()).get("text", "")).strip()
        dt = time.perf_counter() - t0
        dur = len(samples) / rate
        if not text or "[unk]" in text:
            return Transcript(
                text=None, understood=False, reason="not a command", audio_s=dur, decode_s=dt
            )
        return Transcript(text=text, understood=True, reason="ok", audio_s=dur, decode_s=dt)


def create_stt(
    config: SttConfig | None = None, box_ids: Sequence[int] | None = None
) -> SpeechToText:
    """The configured backend."""
    config = config or SttConfig()
    if config.backend == "vosk":
        return VoskStt(config, box_ids)
    return PocketsphinxStt(config, box_ids)


def transcribe_file(stt: SpeechToText, path: str | Path) -> Transcript:
    x, rate = read_wav(path)
    return stt.transcribe(x, rate)
