"""The TTS worker process: one pyttsx3 engine, one JSON line in and out per request.

Run by :class:`interaction.speech.tts.TtsWorker`; pyttsx3's own prints go to
stderr so that stdout carries only the replies.

pyttsx3's espeak driver can return from ``runAndWait`` before the synthesis has
finished (its loop is ended by the proxy's queued ``endLoop`` as soon as it reports
itself not busy; nateshmbhat/pyttsx3#219): a fresh engine did so for 13 of 20 long
sentences on a busy machine, and the file was not there yet. So a reply waits for the
driver's ``finished-utterance``, which it sends after the WAV file is closed.
"""

from __future__ import annotations

import contextlib
import json
import sys
import threading
from pathlib import Path

from interaction.priority import lower_this_thread

#: Syntheses of one request that wrote only a WAV header before it is given up:
#: pyttsx3's espeak driver writes the file when espeak reports the message done,
#: before it adds the samples of that same callback, so a short word whose samples
#: all come in the last callback is saved empty now and then (seen in a fresh-clone
#: test run on "resume").
TRIES = 3


def main() -> int:
    lower_this_thread()  # synthesis is background work (before any thread starts)
    settings = json.loads(sys.argv[1]) if len(sys.argv) > 1 else {}
    reply_out = sys.stdout
    sys.stdout = sys.stderr  # pyttsx3 prints "Audio saved to ..."
    try:
        import pyttsx3
    except ImportError:
        print(
            json.dumps({"ok": False, "error": "pip install pyttsx3 (and Debian espeak-ng)"}),
            file=reply_out,
            flush=True,
        )
        return 1
    engine = pyttsx3.init()
    with contextlib.suppress(Exception):  # an unknown voice keeps espeak-ng's default
        engine.setProperty("voice", settings.get("voice", "gmw/en-us"))
    engine.setProperty("rate", int(settings.get("rate", 150)))
    finished = threading.Event()
    engine.connect("finished-utterance", lambda **_: finished.set())
    wait_s = float(settings.get("wait_s", 15.0))
    for line in sys.stdin:
        try:
            req = json.loads(line)
            out = Path(req["wav"])
            text = str(req["text"]).strip() or " "
            # pyttsx3 writes the file in espeak's callback, where an error is only
            # printed and the utterance never finishes: find an unwritable path first.
            with out.open("wb"):
                pass
            for _ in range(TRIES):
                finished.clear()
                engine.save_to_file(text, str(out))
                engine.runAndWait()
                done = finished.wait(wait_s)
                ok = done and out.is_file() and out.stat().st_size > 44
                if ok or not done:
                    break
            error = "no audio written" if done else f"synthesis not finished after {wait_s} s"
            reply = {"ok": ok, "error": None if ok else error}
        except (KeyError, ValueError, OSError, RuntimeError) as e:
            reply = {"ok": False, "error": f"{type(e).__name__}: {e}"}
        print(json.dumps(reply), file=reply_out, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
