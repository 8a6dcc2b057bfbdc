"""Measurement: grounding accuracy over a case file, and the speech round trip.

Owns the case-file format (one JSON object a line: ``category``, ``scene``
(scene v1), ``utterance``, ``point`` ([x, y, z] or null), optional ``history``
(earlier turns of the same dialogue) and ``expect`` {intent, target, clarify,
ask_to_point}); a case is right when all four expected fields match. Clarify
means a which-one question (not a request to point).
"""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from core.scene import Scene, SceneError
from interaction.dialogue import Dialogue
from interaction.resolver import Point
from interaction.types import Intent

CASE_FILES = {
    "cases": "grounding_cases.jsonl",
    "heldout": "grounding_heldout.jsonl",
    "blind": "grounding_blind.jsonl",
    "blind2": "grounding_blind2.jsonl",
    "blind3": "grounding_blind3.jsonl",
    "blind4": "grounding_blind4.jsonl",
}


def data_path(name: str) -> Path:
    """A file shipped in interaction/data."""
    return Path(str(resources.files("interaction") / "data" / name))


@dataclass(frozen=True, kw_only=True)
class Case:
    """One line of a case file."""

    line: int
    category: str
    scene: Scene
    utterance: str
    point: Point | None
    history: tuple[tuple[str, Point | None], ...]
    expect: dict[str, Any]


def _point(v: object, where: str) -> Point | None:
    if v is None:
        return None
    if not isinstance(v, list) or len(v) != 3 or not all(isinstance(c, int | float) for c in v):
        raise ValueError(f"{where}: point must be [x, y, z] or null")
    return (float(v[0]), float(v[1]), float(v[2]))


def load_cases(path: str | Path) -> list[Case]:
    """Parse a case file; raises ValueError naming the line and field."""
    p = Path(path)
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except OSError as e:
        raise ValueError(f"cannot read case file {p}: {e.strerror}") from e
    cases: list[Case] = []
    scenes: dict[str, Scene] = {}
    for n, raw in enumerate(lines, 1):
        if not raw.strip():
            continue
        where = f"{p.name}:{n}"
        try:
            d = json.loads(raw)
        except json.JSONDecodeError as e:
            raise ValueError(f"{where}: not JSON ({e.msg})") from e
        if not isinstance(d, dict):
            raise ValueError(f"{where}: a case must be a JSON object")
        for key in ("scene", "utterance", "expect"):
            if key not in d:
                raise ValueError(f"{where}: {key} is missing")
        key = json.dumps(d["scene"], sort_keys=True)
        if key not in scenes:
            try:
                scenes[key] = Scene.from_dict(d["scene"])
            except SceneError as e:
                raise ValueError(f"{where}: scene: {e}") from e
        exp = d["expect"]
        if not isinstance(exp, dict) or "intent" not in exp:
            raise ValueError(f"{where}: expect must be an object with an intent")
        try:
            Intent(exp["intent"])
        except ValueError as e:
            raise ValueError(f"{where}: expect.intent {exp['intent']!r} is not an intent") from e
        hist = tuple(
            (str(h["utterance"]), _point(h.get("point"), where)) for h in d.get("history", [])
        )
        cases.append(
            Case(
                line=n,
                category=str(d.get("category", "uncategorised")),
                scene=scenes[key],
                utterance=str(d["utterance"]),
                point=_point(d.get("point"), where),
                history=hist,
                expect={
                    "intent": exp["intent"],
                    "target": exp.get("target"),
                    "clarify": bool(exp.get("clarify", False)),
                    "ask_to_point": bool(exp.get("ask_to_point", False)),
                },
            )
        )
    if not cases:
        raise ValueError(f"{p}: no cases")
    return cases


def _pct(xs: list[float], q: float) -> float:
    if not xs:
        return 0.0
    s = sorted(xs)
    return s[min(len(s) - 1, round(q * (len(s) - 1)))]


def evaluate_grounding(
    cases: Iterable[Case],
    *,
    llm: Any = None,
    llm_timeout_s: float = 3.0,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Accuracy overall and per category, rules latency, and (with an LLM) what it changed."""
    per: dict[str, list[int]] = {}
    rules_ms: list[float] = []
    llm_ms: list[float] = []
    failures: list[dict[str, Any]] = []
    llm_used = llm_fixed = llm_broke = 0
    n = ok_total = 0
    for i, case in enumerate(cases):
        dialogue = Dialogue()
        for utt, pt in case.history:
            dialogue.ground(case.scene, utt, pt)
        t0 = time.perf_counter()
        g = dialogue.ground(case.scene, case.utterance, case.point)
        rules_ms.append((time.perf_counter() - t0) * 1000)
        ok = _matches(g.to_dict(), g.clarify, case.expect)
        if llm is not None and g.intent is Intent.UNKNOWN:
            d2 = Dialogue()
            for utt, pt in case.history:
                d2.ground(case.scene, utt, pt)
            t1 = time.perf_counter()
            g2 = d2.ground(
                case.scene, case.utterance, case.point, llm=llm, llm_timeout_s=llm_timeout_s
            )
            llm_ms.append((time.perf_counter() - t1) * 1000)
            llm_used += 1
            ok2 = _matches(g2.to_dict(), g2.clarify, case.expect)
            llm_fixed += int(ok2 and not ok)
            llm_broke += int(ok and not ok2)
            ok, g = ok2, g2
        n += 1
        ok_total += int(ok)
        per.setdefault(case.category, [0, 0])
        per[case.category][0] += int(ok)
        per[case.category][1] += 1
        if not ok:
            failures.append(
                {
                    "line": case.line,
                    "category": case.category,
                    "utterance": case.utterance[:120],
                    "expect": case.expect,
                    "got": {
                        "intent": g.intent.value,
                        "target": g.target,
                        "clarify": g.clarify,
                        "ask_to_point": g.ask_to_point,
                        "source": g.source,
                    },
                }
            )
        if progress is not None:
            progress(i + 1)
    result: dict[str, Any] = {
        "cases": n,
        "correct": ok_total,
        "accuracy": round(ok_total / n, 4) if n else 0.0,
        "per_category": {
            k: {"correct": v[0], "cases": v[1], "accuracy": round(v[0] / v[1], 4)}
            for k, v in sorted(per.items())
        },
        "rules_latency_ms": {
            "median": round(statistics.median(rules_ms), 3) if rules_ms else 0.0,
            "p95": round(_pct(rules_ms, 0.95), 3),
            "max": round(max(rules_ms), 3) if rules_ms else 0.0,
        },
        "failures": failures,
    }
    if llm is not None:
        result["llm"] = {
            "calls": llm_used,
            "fixed": llm_fixed,
            "broke": llm_broke,
            "net_gain_cases": llm_fixed - llm_broke,
            "latency_ms": {
                "median": round(statistics.median(llm_ms), 1) if llm_ms else 0.0,
                "p95": round(_pct(llm_ms, 0.95), 1),
                "max": round(max(llm_ms), 1) if llm_ms else 0.0,
            },
        }
    return result


def _matches(got: dict[str, Any], clarify: bool, exp: dict[str, Any]) -> bool:
    return bool(
        got["intent"] == exp["intent"]
        and got["target"] == exp["target"]
        and clarify == exp["clarify"]
        and got["ask_to_point"] == exp["ask_to_point"]
    )


def speech_phrases(box_ids: list[int]) -> list[str]:
    """The round-trip set: every fixed command and box phrases of the spoken grammar."""
    from core.scene import COLORS
    from interaction.speech.stt import FIXED_COMMANDS, ORDINAL_WORDS, number_word

    phrases = list(FIXED_COMMANDS)
    for i in box_ids:
        phrases.append(f"take box {number_word(i)}")
    for i in box_ids[::3]:
        phrases.append(f"hold box {number_word(i)}")
    for c in COLORS:
        phrases.append(f"take the {c} box")
    for s in ("small", "large"):
        phrases.append(f"the {s} blue one")
    for o in ORDINAL_WORDS[:4]:
        phrases.append(f"{o} from the left")
        phrases.append(f"{o} from the right")
    phrases += [
        "the top one",
        "the bottom one",
        "the one on the left",
        "this one",
        "that box",
        "grab the top left box",
        "the box on top of box two",
        "take the box under box five",
        "pick up the red box",
        "please take box four",
    ]
    return phrases


GARBAGE_AUDIO = ("silence", "white noise", "hum", "long speech", "out of vocabulary")


#: Voices of the round trip: two espeak-ng en-us voices at two speaking rates, so the
#: measure is not one tuned voice.
SPEECH_VOICES = ("gmw/en-us@150", "gmw/en-us+f3@170")


def _voice(spec: str) -> tuple[str, int]:
    name, _, rate = spec.partition("@")
    try:
        return name, int(rate) if rate else 150
    except ValueError as e:
        raise ValueError(f"voice {spec!r}: expected VOICE or VOICE@WPM") from e


def evaluate_speech(
    box_ids: list[int],
    *,
    workdir: Path,
    voices: tuple[str, ...] = SPEECH_VOICES,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """espeak-ng voices -> pocketsphinx: exact-match rate per voice, and garbage rejection.

    Each voice gets its own recogniser (its cepstral mean adapts within a voice's
    run, as it would to one speaker). Junk audio is tested with the first voice's.
    """
    from interaction.speech.audio import read_wav
    from interaction.speech.stt import PocketsphinxStt
    from interaction.speech.tts import TtsConfig, TtsWorker

    phrases = speech_phrases(box_ids)
    per_voice: dict[str, dict[str, Any]] = {}
    rejected: dict[str, bool] = {}
    done = 0
    for vi, spec in enumerate(voices):
        name, wpm = _voice(spec)
        stt = PocketsphinxStt(box_ids=box_ids)
        exact = 0
        misses: list[dict[str, str | None]] = []
        decode_s: list[float] = []
        with TtsWorker(TtsConfig(voice=name, rate_wpm=wpm)) as tts:
            for i, text in enumerate(phrases):
                wav = tts.synthesize(text, workdir / f"v{vi}_phrase{i:03d}.wav")
                x, rate = read_wav(wav)
                tr = stt.transcribe(x, rate)
                decode_s.append(tr.decode_s)
                if tr.text == text:
                    exact += 1
                else:
                    misses.append({"said": text, "heard": tr.text})
                done += 1
                if progress is not None:
                    progress(done)
            if vi == 0:
                rejected = _junk_rejected(stt, tts, workdir)
        per_voice[spec] = {
            "phrases": len(phrases),
            "exact": exact,
            "exact_rate": round(exact / len(phrases), 4),
            "misses": misses,
            "decode_s": {
                "median": round(statistics.median(decode_s), 3),
                "p95": round(_pct(decode_s, 0.95), 3),
            },
        }
    total = sum(v["exact"] for v in per_voice.values())
    n = len(phrases) * len(voices)
    return {
        "phrases": n,
        "exact": total,
        "exact_rate": round(total / n, 4) if n else 0.0,
        "voices": per_voice,
        "garbage_rejected": rejected,
    }


def _junk_rejected(stt: Any, tts: Any, workdir: Path) -> dict[str, bool]:
    """Silence, noise, hum, long speech, out-of-vocabulary speech: never a motion intent."""
    import numpy as np

    from core.scene import Box, Scene
    from interaction.dialogue import ground
    from interaction.speech.audio import read_wav, write_wav
    from interaction.types import MOTION_INTENTS

    rng = np.random.default_rng(0)
    rate = 16000
    garbage = {
        "silence": np.zeros(rate * 2),
        "white noise": rng.normal(0, 0.1, rate * 2),
        "hum": 0.2 * np.sin(2 * np.pi * 50 * np.arange(rate * 2) / rate),
    }
    files = {}
    for name, sig in garbage.items():
        files[name] = write_wav(workdir / f"{name.replace(' ', '_')}.wav", sig, rate)
    files["long speech"] = tts.synthesize("take box three. " * 12, workdir / "long.wav")
    files["out of vocabulary"] = tts.synthesize(
        "the weather is lovely in paris today", workdir / "oov.wav"
    )
    scene = Scene(boxes=(Box(id=3, size=(0.2, 0.2, 0.2), position=(0.3, 0.1, 0.1)),))
    rejected = {}
    for name, path in files.items():
        x, r = read_wav(path)
        tr = stt.transcribe(x, r)
        intent = ground(scene, tr.text).intent if tr.text else Intent.UNKNOWN
        rejected[name] = not tr.understood and intent not in MOTION_INTENTS
    return rejected
