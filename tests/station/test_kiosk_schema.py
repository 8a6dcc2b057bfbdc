"""Schemathesis against the kiosk's OpenAPI document, on a live simulated cell.

Two properties, over generated requests to every documented operation:

- without a session (or without the CSRF token) nothing reaches the cell: every
  state-changing entry point of the live station is wrapped and must not be called,
  and the answer is 401 / 403 (or 4xx), never 5xx;
- with a session and the CSRF token, no request makes the server fail (no 5xx).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest
import schemathesis
from fastapi import FastAPI
from hypothesis import HealthCheck, given, settings

from station.kiosk.app import create_app
from station.kiosk.config import BindConfig, LimitsConfig, StationConfig, TtsConfig
from station.kiosk.live import LiveStation
from station.kiosk.security import COOKIE
from station.kiosk.speech import KioskSpeech

pytestmark = pytest.mark.slow

CHANGING = ("type_text", "speak", "stop", "resume", "task_done", "task_cant")


class Kiosk:
    """The app on a live station whose state-changing entry points are recorded."""

    def __init__(self) -> None:
        self.config = StationConfig(
            seed=1,
            boxes=3,
            log_dir="",
            bind=BindConfig(allowed_hosts=("testserver",)),
            tts=TtsConfig(enabled=False),
            limits=LimitsConfig(rate_per_min=100_000),
        )
        self.station = LiveStation(self.config)
        self.calls: list[str] = []
        for name in CHANGING:
            setattr(self.station, name, self._recording(name, getattr(self.station, name)))
        self.app: FastAPI = create_app(self.config, self.station, KioskSpeech(self.config))

    def _recording(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def wrapped(*args: Any, **kwargs: Any) -> Any:
            self.calls.append(name)
            return fn(*args, **kwargs)

        return wrapped


@schemathesis.serializer("audio/wav")
def _wav(ctx: Any, value: Any) -> bytes:
    """Generated audio bodies: bytes as they are, anything else as its text."""
    return value if isinstance(value, bytes) else str(value).encode()


# Built at import (the cell starts in the fixture): the operations parametrize the tests.
KIOSK = Kiosk()
SCHEMA = schemathesis.openapi.from_asgi("/openapi.json", KIOSK.app)
OPERATIONS: dict[str, Any] = {}
for _result in SCHEMA.get_all_operations():
    _op = _result.ok()  # type: ignore[union-attr]  # an invalid schema raises here
    OPERATIONS[_op.label] = _op
LIMITS = settings(
    max_examples=10,
    deadline=None,
    database=None,
    suppress_health_check=list(HealthCheck),
)


@pytest.fixture(scope="module")
def kiosk() -> Iterator[Kiosk]:
    KIOSK.station.start()
    yield KIOSK
    KIOSK.station.close()


@pytest.fixture(scope="module")
def auth(kiosk: Kiosk) -> dict[str, str]:
    from fastapi.testclient import TestClient

    with TestClient(kiosk.app) as client:
        r = client.post("/api/login", json={"name": "supervisor", "password": "supervisor"})
        r.raise_for_status()
        return {"csrf": r.json()["csrf"], "token": r.cookies[COOKIE]}


def run_cases(label: str, check: Callable[[Any], None]) -> None:
    """Generated requests for one operation, each checked by ``check``."""

    @LIMITS
    @given(OPERATIONS[label].as_strategy())
    def run(case: Any) -> None:
        check(case)

    run()


def test_every_route_is_in_the_document() -> None:
    documented = {label.split(" ", 1)[1] for label in OPERATIONS}
    for route in KIOSK.app.routes:
        path = getattr(route, "path", "")
        if path.startswith("/api/"):
            assert path in documented, f"{path} is not in the OpenAPI document"


@pytest.mark.parametrize("label", sorted(set(OPERATIONS) - {"POST /api/login"}))
def test_no_state_change_without_a_session(label: str, kiosk: Kiosk) -> None:
    def check(case: Any) -> None:
        before = len(kiosk.calls)
        response = case.call()
        assert response.status_code < 500, response.text
        if case.method.upper() != "GET":
            assert response.status_code in (401, 403, 413, 422), response.text
        assert len(kiosk.calls) == before, f"{label} changed state without a session"

    run_cases(label, check)


@pytest.mark.parametrize("label", sorted(set(OPERATIONS) - {"POST /api/login", "POST /api/logout"}))
def test_no_state_change_without_csrf_token(label: str, kiosk: Kiosk, auth: dict[str, str]) -> None:
    def check(case: Any) -> None:
        before = len(kiosk.calls)
        response = case.call(cookies={COOKIE: auth["token"]}, headers={"X-CSRF-Token": "forged"})
        assert response.status_code < 500, response.text
        if case.method.upper() != "GET":
            assert response.status_code in (403, 413, 422), response.text
        assert len(kiosk.calls) == before, f"{label} changed state without the CSRF token"

    run_cases(label, check)


@pytest.mark.parametrize("label", sorted(set(OPERATIONS) - {"POST /api/logout"}))
def test_no_server_error_with_a_session(label: str, kiosk: Kiosk, auth: dict[str, str]) -> None:
    def check(case: Any) -> None:
        response = case.call(
            cookies={COOKIE: auth["token"]}, headers={"X-CSRF-Token": auth["csrf"]}
        )
        assert response.status_code < 500, f"{label}: {response.text}"

    run_cases(label, check)
