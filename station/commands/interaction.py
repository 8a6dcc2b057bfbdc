"""`shelfmate ground | say | listen | eval grounding | eval speech`: words, speech, measurement.

The ``eval`` command owns a sub-subparser (``parser.eval_targets``) so that
other command groups can add their own targets (``eval perception``) later.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from interaction.errors import InteractionError
from station.commands import group


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    g = sub.add_parser("ground", help="ground one utterance in a scene (intent, target, question)")
    g.add_argument("scene", help="scene file (scene format v1)")
    g.add_argument("utterance", help="what the person said or typed")
    g.add_argument("--point", default=None, help="pointed point X,Y,Z in the shelf frame, metres")
    g.add_argument("--llm", action="store_true", help="let the LLM re-parse what rules cannot")
    g.add_argument("--model", default=None, help="GGUF model file (default: packaged Gemma 3 270M)")
    g.add_argument("--json", action="store_true", help="print one JSON object")
    g.set_defaults(func=run_ground)

    s = sub.add_parser("say", help="speak text into a WAV file (pyttsx3 / espeak-ng)")
    s.add_argument("text")
    s.add_argument("--wav", required=True, help="WAV file to write")
    s.add_argument("--voice", default="gmw/en-us", help="espeak-ng voice id")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=run_say)

    ls = sub.add_parser("listen", help="transcribe a WAV file (offline speech-to-text)")
    ls.add_argument("wav")
    ls.add_argument("--scene", default=None, help="scene file: its box ids go in the grammar")
    ls.add_argument("--backend", default="pocketsphinx", choices=["pocketsphinx", "vosk"])
    ls.add_argument("--vosk-model-dir", default=None, help="vosk model directory")
    ls.add_argument("--json", action="store_true", help="print one JSON object")
    ls.set_defaults(func=run_listen)

    targets = group(sub, "eval", "measure a component (grounding, speech, perception ...)")

    eg = targets.add_parser("grounding", help="accuracy of grounding over a case file")
    eg.add_argument(
        "cases",
        help="case file (JSON lines); shipped: cases, heldout, blind, blind2, blind3, blind4",
    )
    eg.add_argument(
        "--llm", action="store_true", help="LLM fallback for what the rules cannot parse"
    )
    eg.add_argument("--model", default=None, help="GGUF model file")
    eg.add_argument("--failures", action="store_true", help="print the failed cases")
    eg.add_argument("--json", action="store_true", help="print one JSON object")
    eg.set_defaults(func=run_eval_grounding)

    es = targets.add_parser("speech", help="espeak-ng -> pocketsphinx round trip of the commands")
    es.add_argument("--boxes", type=int, default=12, help="box ids 1..N in the grammar")
    es.add_argument(
        "--voice",
        action="append",
        default=None,
        help="espeak-ng voice VOICE or VOICE@WPM (repeatable; default: gmw/en-us@150 "
        "and gmw/en-us+f3@170)",
    )
    es.add_argument("--json", action="store_true", help="print one JSON object")
    es.set_defaults(func=run_eval_speech)


def _wrap(e: InteractionError) -> ValueError:
    return ValueError(str(e))


def _parse_point(text: str | None) -> tuple[float, float, float] | None:
    if text is None:
        return None
    parts = text.split(",")
    try:
        x, y, z = (float(p) for p in parts)
    except ValueError as e:
        raise ValueError(f"--point must be X,Y,Z in metres, got {text!r}") from e
    return (x, y, z)


def _llm(model: str | None) -> Any:
    from interaction.llm import LlmConfig, LlmParser

    p = LlmParser(LlmConfig(model_path=Path(model) if model else None))
    p.load()
    return p


def run_ground(args: argparse.Namespace) -> dict[str, Any]:
    from core.scene import Scene
    from interaction.dialogue import ground

    scene = Scene.load(args.scene)
    point = _parse_point(args.point)
    try:
        llm = _llm(args.model) if args.llm else None
        g = ground(scene, args.utterance, point, llm=llm)
    except InteractionError as e:
        raise _wrap(e) from e
    result = g.to_dict()
    if not args.json:
        target = f"box {g.target}" if g.target is not None else "no box"
        print(f"{g.intent.value}: {target} ({g.source})")
        print(g.reply)
    return result


def run_say(args: argparse.Namespace) -> dict[str, Any]:
    from interaction.speech.tts import TtsConfig, synthesize

    t0 = time.perf_counter()
    try:
        out = synthesize(args.text, args.wav, TtsConfig(voice=args.voice))
    except InteractionError as e:
        raise _wrap(e) from e
    result = {"wav": str(out), "seconds": round(time.perf_counter() - t0, 3)}
    if not args.json:
        print(f"wrote {out}")
    return result


def run_listen(args: argparse.Namespace) -> dict[str, Any]:
    from core.scene import Scene
    from interaction.parser import parse
    from interaction.speech.stt import SttConfig, create_stt, transcribe_file

    scene = Scene.load(args.scene) if args.scene else None
    try:
        cfg = SttConfig(
            backend=args.backend,
            vosk_model_dir=Path(args.vosk_model_dir) if args.vosk_model_dir else None,
        )
        stt = create_stt(cfg, box_ids=scene.ids() if scene else None)
        tr = transcribe_file(stt, args.wav)
    except InteractionError as e:
        raise _wrap(e) from e
    result = tr.to_dict()
    if tr.text is None:
        result["grounding"] = {"intent": "unknown", "target": None}
    elif scene is not None:
        from interaction.dialogue import ground

        result["grounding"] = ground(scene, tr.text).to_dict()
    else:
        p = parse(tr.text)
        result["grounding"] = {
            "intent": (p.intent.value if p.intent else "extract"),
            "target": None,
        }
    if not args.json:
        print(tr.text if tr.text else f"(nothing understood: {tr.reason})")
    return result


def run_eval_grounding(args: argparse.Namespace) -> dict[str, Any]:
    from interaction.evaluate import CASE_FILES, data_path, evaluate_grounding, load_cases

    path = data_path(CASE_FILES[args.cases]) if args.cases in CASE_FILES else Path(args.cases)
    cases = load_cases(path)
    try:
        llm = _llm(args.model) if args.llm else None
        bar = _progress(len(cases), "grounding", enabled=bool(args.llm))
        result = evaluate_grounding(cases, llm=llm, progress=bar.update_to if bar else None)
        if bar:
            bar.close()
    except InteractionError as e:
        raise _wrap(e) from e
    result["file"] = str(path)
    if not args.failures:
        result["failures"] = result["failures"][:20]
    if not args.json:
        print(f"{path}: {result['correct']}/{result['cases']} = {result['accuracy']:.1%}")
        for cat, v in result["per_category"].items():
            print(f"  {cat:16s} {v['correct']:3d}/{v['cases']:3d}  {v['accuracy']:.1%}")
        lat = result["rules_latency_ms"]
        print(f"rules latency: median {lat['median']:.2f} ms, p95 {lat['p95']:.2f} ms")
        if "llm" in result:
            m = result["llm"]
            print(
                f"llm: {m['calls']} calls, fixed {m['fixed']}, broke {m['broke']}, "
                f"p95 {m['latency_ms']['p95']:.0f} ms"
            )
        if args.failures:
            for f in result["failures"]:
                print(
                    f"  line {f['line']} [{f['category']}] {f['utterance']!r}: "
                    f"expected {f['expect']} got {f['got']}"
                )
    return result


def run_eval_speech(args: argparse.Namespace) -> dict[str, Any]:
    from interaction.evaluate import SPEECH_VOICES, evaluate_speech, speech_phrases

    ids = list(range(1, args.boxes + 1))
    voices = tuple(args.voice) if args.voice else SPEECH_VOICES
    bar = _progress(len(speech_phrases(ids)) * len(voices), "speech", enabled=True)
    try:
        with tempfile.TemporaryDirectory(prefix="shelfmate-speech-") as d:
            result = evaluate_speech(
                ids, workdir=Path(d), voices=voices, progress=bar.update_to if bar else None
            )
    except InteractionError as e:
        raise _wrap(e) from e
    finally:
        if bar:
            bar.close()
    if not args.json:
        print(
            f"round trip: {result['exact']}/{result['phrases']} = {result['exact_rate']:.1%} exact"
        )
        for voice, v in result["voices"].items():
            print(f"  {voice}: {v['exact']}/{v['phrases']} = {v['exact_rate']:.1%}")
            for m in v["misses"]:
                print(f"    said {m['said']!r}, heard {m['heard']!r}")
        print(f"garbage rejected: {result['garbage_rejected']}")
    return result


class _Bar:
    def __init__(self, total: int, desc: str) -> None:
        from tqdm import tqdm  # type: ignore[import-untyped, unused-ignore]

        self._bar = tqdm(total=total, desc=desc, file=sys.stderr, leave=False)

    def update_to(self, n: int) -> None:
        self._bar.update(n - self._bar.n)

    def close(self) -> None:
        self._bar.close()


def _progress(total: int, desc: str, *, enabled: bool) -> _Bar | None:
    return _Bar(total, desc) if enabled and sys.stderr.isatty() else None
