"""The kiosk's HTTP API on a live simulated cell (FastAPI TestClient, real time)."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from hal.errors import ConfigError
from hal.factory import RigConfig
from hal.sim.operator import SimOperator
from station.kiosk.app import create_app, guarded
from station.kiosk.config import (
    BindConfig,
    LimitsConfig,
    StationConfig,
    TtsConfig,
    UserConfig,
    config_from_mapping,
    load_config,
)
from station.kiosk.live import LiveStation
from station.kiosk.security import hash_password, verify_password
from station.kiosk.speech import KioskSpeech

pytestmark = pytest.mark.slow


def kiosk_config(tmp: Path, **kw: Any) -> StationConfig:
    base: dict[str, Any] = {
        "seed": 3,
        "boxes": 5,
        "roles": "robot",
        "log_dir": str(tmp / "logs"),
        "bind": BindConfig(allowed_hosts=("testserver",)),
        "tts": TtsConfig(enabled=False),
        "limits": LimitsConfig(max_body_bytes=200_000),
    }
    base.update(kw)
    return StationConfig(**base)


@pytest.fixture(scope="module")
def kiosk(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[LiveStation, TestClient]]:
    config = kiosk_config(tmp_path_factory.mktemp("kiosk"))
    station = LiveStation(config)
    station.start()
    app = create_app(config, station, KioskSpeech(config))
    try:
        with TestClient(guarded(app, config)) as client:
            yield station, client
    finally:
        station.close()


def login(client: TestClient, name: str = "operator") -> dict[str, str]:
    """Log in (the cookie stays on the client); the CSRF header to send."""
    r = client.post("/api/login", json={"name": name, "password": name})
    assert r.status_code == 200, r.text
    return {"X-CSRF-Token": r.json()["csrf"]}


def until(pred: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def test_command_without_session_is_401(kiosk: tuple[LiveStation, TestClient]) -> None:
    _, client = kiosk
    client.cookies.clear()
    assert client.post("/api/command", json={"text": "clear the shelf"}).status_code == 401
    assert client.post("/api/stop").status_code == 401
    assert client.get("/api/state").status_code == 401
    r = client.get("/", follow_redirects=False)
    assert r.status_code == 303
    assert r.headers["location"] == "/login"


def test_wrong_password_is_401(kiosk: tuple[LiveStation, TestClient]) -> None:
    _, client = kiosk
    r = client.post("/api/login", json={"name": "operator", "password": "nope"})
    assert r.status_code == 401
    r = client.post("/api/login", json={"name": "nobody", "password": "nope"})
    assert r.status_code == 401


def test_command_without_csrf_token_is_403(kiosk: tuple[LiveStation, TestClient]) -> None:
    _, client = kiosk
    login(client)
    r = client.post("/api/command", json={"text": "clear the shelf"})
    assert r.status_code == 403
    r = client.post(
        "/api/command", json={"text": "clear the shelf"}, headers={"X-CSRF-Token": "forged"}
    )
    assert r.status_code == 403


def test_foreign_host_header_is_refused(kiosk: tuple[LiveStation, TestClient]) -> None:
    _, client = kiosk
    r = client.get("/login", headers={"Host": "attacker.example"})
    assert r.status_code == 400
    assert client.get("/login").status_code == 200


def test_foreign_origin_on_a_post_is_refused(kiosk: tuple[LiveStation, TestClient]) -> None:
    _, client = kiosk
    csrf = login(client)
    r = client.post(
        "/api/command",
        json={"text": "hello"},
        headers={**csrf, "Origin": "http://attacker.example"},
    )
    assert r.status_code == 403


def test_oversized_body_is_413(kiosk: tuple[LiveStation, TestClient]) -> None:
    _, client = kiosk
    csrf = login(client)
    r = client.post(
        "/api/speech",
        content=b"\0" * 300_000,
        headers={**csrf, "Content-Type": "audio/wav"},
    )
    assert r.status_code == 413


def test_bad_audio_is_422(kiosk: tuple[LiveStation, TestClient]) -> None:
    _, client = kiosk
    csrf = login(client)
    r = client.post(
        "/api/speech", content=b"not a wav", headers={**csrf, "Content-Type": "audio/wav"}
    )
    assert r.status_code == 422


def test_spoken_command_is_heard_by_the_tree(
    kiosk: tuple[LiveStation, TestClient], tmp_path: Path
) -> None:
    from interaction.speech.tts import synthesize

    station, client = kiosk
    csrf = login(client)
    wav = synthesize("what are you doing", tmp_path / "say.wav").read_bytes()
    r = client.post("/api/speech", content=wav, headers={**csrf, "Content-Type": "audio/wav"})
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["understood"], out
    until(
        lambda: any(
            d["source"] == "speech" and d["text"] == out["text"]
            for d in station.snapshot().dialogue
        ),
        5,
        "the tree to hear it",
    )


def test_typed_command_reaches_the_tree_and_the_robot_answers(
    kiosk: tuple[LiveStation, TestClient],
) -> None:
    station, client = kiosk
    csrf = login(client)
    r = client.post("/api/command", json={"text": "clear the shelf"}, headers=csrf)
    assert r.status_code == 200

    def robot_said() -> list[str]:
        st = client.get("/api/state").json()
        return [d["text"] for d in st["dialogue"] if d["source"] == "robot"]

    until(lambda: any("clear the shelf" in t for t in robot_said()), 30, "the robot's answer")
    heard = [d for d in station.snapshot().dialogue if d["kind"] == "heard"]
    assert any(d["text"] == "clear the shelf" and d["source"] == "text" for d in heard)


def test_stop_stops_the_arm_and_resume_needs_a_supervisor(
    kiosk: tuple[LiveStation, TestClient],
) -> None:
    station, client = kiosk
    csrf = login(client)
    said = [d["text"] for d in station.snapshot().dialogue if d["source"] == "robot"]
    if not any("clear the shelf" in t for t in said):
        client.post("/api/command", json={"text": "clear the shelf"}, headers=csrf)
    arm = station.cell.rig.arm
    until(lambda: arm.state().moving, 60, "the arm to move")
    r = client.post("/api/stop", headers=csrf)
    assert r.status_code == 200
    assert not arm.state().moving  # stopped by the request itself, before the next tick
    until(lambda: client.get("/api/state").json()["stopped"], 5, "the latched stop")
    # An operator cannot resume, nor with an operator's password.
    assert client.post("/api/resume", json={}, headers=csrf).status_code == 403
    r = client.post("/api/resume", json={"name": "operator", "password": "operator"}, headers=csrf)
    assert r.status_code == 403
    # Nor by saying or typing "resume": the words reach the tree, which would resume.
    r = client.post("/api/command", json={"text": "resume"}, headers=csrf)
    assert r.status_code == 403
    time.sleep(0.3)  # a few ticks: nothing may resume
    assert client.get("/api/state").json()["stopped"]
    assert not arm.state().moving
    # A supervisor can: typed at the kiosk, or from their own session.
    r = client.post(
        "/api/resume", json={"name": "supervisor", "password": "supervisor"}, headers=csrf
    )
    assert r.status_code == 200
    until(lambda: not client.get("/api/state").json()["stopped"], 10, "the resume")


def test_person_buttons_without_a_task_are_409(kiosk: tuple[LiveStation, TestClient]) -> None:
    station, client = kiosk
    csrf = login(client)
    if station.snapshot().task is None:
        assert client.post("/api/task/done", json={}, headers=csrf).status_code == 409
        assert client.post("/api/task/cant", json={"box": 1}, headers=csrf).status_code == 409


def test_an_answer_for_another_task_is_409_and_leaves_it(
    kiosk: tuple[LiveStation, TestClient],
) -> None:
    """Done / Can't name the task they answer (box and kind); a stale page's answer for
    an earlier task is refused and the current task goes on."""
    station, client = kiosk
    csrf = login(client)
    op = station.cell.rig.operator
    assert isinstance(op, SimOperator)
    box = sorted(op.runtime.world.box_ids())[0]
    op.give("extract", box)
    try:
        for body in ({"box": box, "kind": "hold"}, {"box": box + 1, "kind": "extract"}):
            r = client.post("/api/task/cant", json=body, headers=csrf)
            assert r.status_code == 409, r.text
            assert op.state().task is not None
        r = client.post("/api/task/cant", json={"box": box, "kind": "extract"}, headers=csrf)
        assert r.status_code == 200, r.text
        assert op.state().task is None
    finally:
        if op.state().task is not None:
            op.withdraw()


def test_a_spoken_done_answers_the_persons_task_and_is_heard(
    kiosk: tuple[LiveStation, TestClient],
) -> None:
    station, _ = kiosk
    op = station.cell.rig.operator
    assert isinstance(op, SimOperator)
    box = sorted(op.runtime.world.box_ids())[-1]
    task = op.give("hold", box)
    try:
        station.speak("take box 3")  # not an answer: the task goes on
        assert op.state().task == task
        station.speak("I'm done.")
        answer = op.state().answer_to(task.task_id)
        assert answer is not None
        assert (answer.outcome, answer.source) == ("done", "speech")
        assert op.holding == box  # Done carried the hold out on the simulated shelf
    finally:
        if op.state().task is not None:
            op.withdraw()
        op.release_hold()


def test_logs_list_the_recording_and_review_it(kiosk: tuple[LiveStation, TestClient]) -> None:
    _, client = kiosk
    login(client)
    logs = client.get("/api/logs").json()["logs"]
    assert logs
    assert logs[0]["recording"]
    r = client.get(f"/api/logs/{logs[0]['name']}/report")
    assert r.status_code == 200
    assert "<html" in r.text.lower()
    assert client.get("/api/logs/..%2Fsecret.mcap/report").status_code == 404
    assert client.get("/api/logs/nope.mcap/report").status_code == 404


def test_openapi_document_has_response_models(kiosk: tuple[LiveStation, TestClient]) -> None:
    _, client = kiosk
    doc = client.get("/openapi.json").json()
    for path, methods in doc["paths"].items():
        for method, op in methods.items():
            ok = op["responses"].get("200", {})
            assert ok.get("content"), f"{method} {path} has no 200 response content"
            if path != "/api/login":
                assert "401" in op["responses"], f"{method} {path} does not document 401"


def test_config_errors_name_the_key(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"station\.bind\.port"):
        config_from_mapping({"bind": {"port": "eighty"}})
    with pytest.raises(ConfigError, match="colour"):
        config_from_mapping({"colour": 1})
    with pytest.raises(ConfigError, match=r"needs arm\.address"):
        config_from_mapping({"backend": "real"})
    with pytest.raises(ConfigError, match=r"role 'admin'"):
        config_from_mapping({"users": [{"name": "a", "role": "admin", "password": "x"}]})
    with pytest.raises(ConfigError, match="supervisor"):
        config_from_mapping({"users": [{"name": "a", "password": "x"}]})
    toml = tmp_path / "station.toml"
    toml.write_text(
        'seed = 4\n[bind]\nport = 9000\n[[users]]\nname = "s"\nrole = "supervisor"\n'
        f'password_hash = "{hash_password("pw")}"\n'
    )
    cfg = load_config(toml, port=9001)
    assert cfg.seed == 4
    assert cfg.bind.port == 9001
    assert cfg.bind.host == "127.0.0.1"
    assert verify_password(cfg.users[0], "pw")
    assert not verify_password(cfg.users[0], "px")


def test_users_need_one_password_kind() -> None:
    with pytest.raises(ConfigError, match="exactly one"):
        UserConfig(name="a", password="x", password_hash="y")


def test_the_example_config_loads() -> None:
    import station.kiosk

    example = Path(station.kiosk.__file__).parent / "station.example.toml"
    cfg = load_config(example)
    assert cfg == StationConfig()


class _LinkDropsStation(LiveStation):
    """A station whose (simulated) arm loses its link after 40 calls."""

    def _rig_config(self) -> RigConfig:
        rig = super()._rig_config()
        faults = {"comms_lost_after_calls": 40}
        return replace(rig, arm=replace(rig.arm, settings={**rig.arm.settings, "faults": faults}))


def test_a_lost_arm_link_keeps_the_cell_running_and_shows_the_arm_as_unknown(
    tmp_path: Path,
) -> None:
    config = kiosk_config(tmp_path)
    station = _LinkDropsStation(config)
    station.start()
    try:
        until(lambda: station.snapshot().arm_moving is None, 120.0, "the arm's link to drop")
        snap = station.snapshot()
        assert snap.running, "a lost arm link ended the cell (and its log)"
        assert any("CommsLost" in h["message"] for h in snap.hazards)
        with TestClient(guarded(create_app(config, station, KioskSpeech(config)), config)) as c:
            login(c)
            r = c.get("/api/state")
            assert r.status_code == 200, r.text
            assert r.json()["arm_moving"] is None
    finally:
        station.close()
