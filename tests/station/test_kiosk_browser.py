"""The kiosk in a real browser: Debian's chromium driven by Playwright (no browser download).

One shift on seed 3 with 5 boxes (robot and person share the work): log in, ask to
clear the shelf, answer the robot's proposal, press Done for the person's tasks,
press STOP while the arm moves, resume as supervisor. Screenshots go to
``out/kiosk/*.png``.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from station.kiosk.config import BindConfig, StationConfig, TtsConfig
from station.kiosk.server import KioskServer

pytestmark = pytest.mark.slow

CHROMIUM = "/usr/bin/chromium"
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--autoplay-policy=no-user-gesture-required",
]
OUT = Path(__file__).resolve().parents[2] / "out" / "kiosk"

playwright_api = pytest.importorskip("playwright.sync_api")
if not shutil.which(CHROMIUM):
    pytest.skip("Debian chromium is not installed", allow_module_level=True)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[KioskServer]:
    config = StationConfig(
        seed=3,
        boxes=5,
        log_dir=str(tmp_path_factory.mktemp("kiosk-logs")),
        bind=BindConfig(port=0),
        tts=TtsConfig(enabled=True),
    )
    with KioskServer(config) as s:
        yield s


@pytest.fixture(scope="module")
def pw() -> Iterator[Any]:
    with playwright_api.sync_playwright() as p:
        yield p


@pytest.fixture(scope="module")
def browser(pw: Any) -> Iterator[Any]:
    b = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
    yield b
    b.close()


def until(pred: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def shot(page: Any, name: str) -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(OUT / f"{name}.png"))


def log_in(page: Any, name: str) -> None:
    page.fill("#name", name)
    page.fill("#password", name)
    page.click("#login-button")
    page.wait_for_selector("body.main.ready")


def shows_task(page: Any, task: dict[str, Any]) -> bool:
    """The page shows the server's current task (not one from an older poll)."""
    return f"box {task['box']} " in (page.text_content("#task") or "")


def what_is_shown(page: Any, station: Any, clicked: dict[str, Any] | None) -> str:
    """The page's task and messages beside the station's, for a failure message."""
    now = station.snapshot()
    said = [d["text"] for d in now.dialogue[-4:]]
    notes = page.locator(".msg.system").all_inner_texts()[-3:]
    return (
        f"clicked with the server at {clicked}, now {now.task} (tip {now.tip!r}); "
        f"page shows {page.text_content('#task')!r}, page notes {notes}, dialogue {said}"
    )


def press_done(page: Any, station: Any, task: dict[str, Any]) -> None:
    """Press Done for the task the page shows; that task must end (the person's next
    task may begin in the same tick, so "no task" is not the test)."""
    page.click("#done")
    try:
        until(lambda: station.snapshot().task != task, 5, "the task to end")
    except AssertionError as e:
        raise AssertionError(f"{e}: {what_is_shown(page, station, task)}") from e


def stop_and_resume(page: Any, station: Any) -> None:
    """STOP while the arm moves; an operator cannot resume, a supervisor can."""
    arm = station.cell.rig.arm
    shot(page, "03-robot-moving")
    page.click("#stop")
    until(lambda: not arm.state().moving, 2, "the arm to stop")
    page.wait_for_selector("#stopped:not([hidden])", timeout=5_000)
    shot(page, "04-stopped")
    # An operator's session cannot resume; the supervisor types their password.
    page.fill("#sup-name", "operator")
    page.fill("#sup-password", "operator")
    page.click("#resume-as")
    page.wait_for_selector("#resume-error:has-text('supervisor')", timeout=5_000)
    assert station.snapshot().hazards
    page.fill("#sup-name", "supervisor")
    page.fill("#sup-password", "supervisor")
    page.click("#resume-as")
    page.wait_for_selector("#stopped", state="hidden", timeout=10_000)


def test_a_shift_at_the_kiosk(server: KioskServer, browser: Any) -> None:
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    errors: list[str] = []
    audio: list[int] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("response", lambda r: audio.append(r.status) if "/api/audio/" in r.url else None)
    page.goto(server.url + "/")
    page.wait_for_url("**/login")
    shot(page, "01-login")
    log_in(page, "operator")

    # The request, and the robot's question (its proposed split, ending in "OK?").
    page.click("[data-say='clear the shelf']")
    page.wait_for_selector(".msg.robot.asked", timeout=30_000)
    page.wait_for_selector("#brg .node", timeout=10_000)
    shot(page, "02-question")
    page.click("[data-say='yes']")

    # The person's tasks (Done) and the robot's motion (STOP).
    station = server.station
    arm = station.cell.rig.arm
    stopped = False
    done = 0
    answered = max(d["seq"] for d in station.snapshot().dialogue if d["kind"] == "asked")
    deadline = time.monotonic() + 45
    while time.monotonic() < deadline:
        snap = station.snapshot()
        if not stopped and arm.state().moving:
            stop_and_resume(page, station)
            stopped = True
        elif any(d["kind"] == "asked" and d["seq"] > answered for d in snap.dialogue):
            # Asked again (a plan after the resume or after a replan): accept it.
            answered = max(d["seq"] for d in snap.dialogue if d["kind"] == "asked")
            page.click("[data-say='yes']")
        elif snap.task is not None and shows_task(page, snap.task) and page.is_enabled("#done"):
            if done == 0:
                shot(page, "05-person-task")
            press_done(page, station, snap.task)
            done += 1
        said = [d["text"] for d in snap.dialogue if d["source"] == "robot"]
        if stopped and done and any("clear" in t and "shelf is" in t for t in said):
            break
        time.sleep(0.1)
    shot(page, "06-end")
    assert stopped, "the arm never moved, so STOP was not pressed mid-motion"
    assert done >= 1, "no task for the person"
    assert not errors, errors
    assert 200 in audio, "no spoken reply was played"

    page.goto(server.url + "/history")
    page.wait_for_selector(".log-item")
    page.click(".log-item")
    page.frame_locator("#report").locator("h1").wait_for(timeout=30_000)
    shot(page, "07-history")
    page.close()


@pytest.fixture
def microphone_page(pw: Any, tmp_path: Path) -> Iterator[tuple[Any, float]]:
    """A browser whose microphone plays a WAV of espeak-ng saying a command."""
    import numpy as np

    from interaction.speech.audio import read_wav, write_wav
    from interaction.speech.tts import synthesize

    x, rate = read_wav(synthesize("what are you doing", tmp_path / "said.wav"))
    pad = np.zeros(int(0.3 * rate))
    wav = write_wav(tmp_path / "mic.wav", np.concatenate([pad, x, np.zeros(2 * rate)]), rate)
    flags = [
        *FLAGS,
        "--use-fake-ui-for-media-stream",
        "--use-fake-device-for-media-stream",
        f"--use-file-for-fake-audio-capture={wav}",
    ]
    b = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=flags)
    page = b.new_page(viewport={"width": 1280, "height": 800})
    yield page, 0.3 + len(x) / rate + 0.6
    b.close()


def test_push_to_talk_sends_speech_to_the_tree(
    server: KioskServer, microphone_page: tuple[Any, float]
) -> None:
    page, hold_s = microphone_page
    page.goto(server.url + "/login")
    log_in(page, "operator")
    page.wait_for_timeout(500)  # the first poll of the chat
    n_before = page.locator(".msg.system, .msg.person").count()
    page.hover("#talk")
    page.mouse.down()
    # Hold the button while the microphone plays the sentence (polled, with a deadline).
    until(
        lambda: float(page.get_attribute("#talk", "data-seconds") or 0) >= hold_s,
        15,
        "the microphone to play the sentence",
    )
    page.mouse.up()
    msgs = page.locator(".msg.system, .msg.person")
    until(lambda: msgs.count() > n_before, 15, "what was heard in the chat")
    shot(page, "08-push-to-talk")
    new = msgs.all_inner_texts()[n_before:]
    assert any("what are you doing" in t for t in new), new
    heard = [d for d in server.station.snapshot().dialogue if d["kind"] == "heard"]
    assert any(d["source"] == "speech" and d["text"] == "what are you doing" for d in heard)


def test_done_is_offered_once_per_task(server: KioskServer, browser: Any) -> None:
    """A late poll that still shows the task just answered must not offer Done again.

    The page talks to the real server; only the task in ``/api/state`` is set by the
    test, and ``/api/task/done`` is answered by the test (so the shift is not touched).
    """
    import json

    task: dict[str, Any] = {"kind": "extract", "box": 2, "since_s": 1.0}
    polls: list[int] = []
    answered: list[dict[str, Any]] = []

    def state(route: Any) -> None:
        body = route.fetch().json()
        body["task"] = dict(task)
        polls.append(1)
        route.fulfill(status=200, content_type="application/json", body=json.dumps(body))

    def done(route: Any) -> None:
        answered.append(json.loads(route.request.post_data or "{}"))
        route.fulfill(
            status=200,
            content_type="application/json",
            body=json.dumps({"ok": True, "message": "done"}),
        )

    page = browser.new_page(viewport={"width": 1280, "height": 800})
    page.route("**/api/state", state)
    page.route("**/api/task/done", done)
    page.goto(server.url + "/login")
    log_in(page, "operator")
    until(lambda: page.is_enabled("#done"), 10, "Done for box 2")
    page.click("#done")
    # Sync Playwright runs route handlers only inside its own calls: wait in the page.
    until(lambda: page.wait_for_timeout(50) or len(answered) == 1, 5, "the Done request")
    seen = len(polls)
    until(lambda: page.wait_for_timeout(50) or len(polls) >= seen + 3, 10, "three more polls")
    assert shows_task(page, task), "the page stopped showing box 2"
    assert page.is_disabled("#done"), "Done was offered again for the task just answered"
    task.update(box=4, since_s=5.0)  # the next task
    until(lambda: page.is_enabled("#done") and shows_task(page, task), 10, "Done for box 4")
    assert answered == [{"box": 2, "kind": "extract"}]
    page.close()
