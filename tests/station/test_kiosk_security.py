"""The kiosk's request guard on its own: rate limit, WebSocket Origin, Host forms."""

from __future__ import annotations

import asyncio
from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from fastapi.testclient import TestClient

from station.kiosk.config import UserConfig
from station.kiosk.security import (
    BodyTooLarge,
    GuardMiddleware,
    RateLimiter,
    Sessions,
    csrf_ok,
)


def guarded_app(per_min: int = 1000) -> GuardMiddleware:
    app = FastAPI()

    @app.get("/api/ping")
    def ping() -> dict[str, bool]:
        return {"ok": True}

    @app.post("/api/stop")
    def stop() -> dict[str, bool]:
        return {"ok": True}

    @app.post("/api/echo")
    async def echo(request: Request) -> dict[str, int]:
        return {"bytes": len(await request.body())}

    @app.exception_handler(BodyTooLarge)
    async def too_large(request: Request, exc: BodyTooLarge) -> JSONResponse:
        return JSONResponse({"detail": "request body too large"}, status_code=413)

    return GuardMiddleware(
        app,
        allowed_hosts={"testserver", "127.0.0.1", "localhost"},
        max_body_bytes=100,
        limiter=RateLimiter(per_min),
    )


def test_a_client_over_the_rate_limit_gets_429_but_stop_still_works() -> None:
    client = TestClient(guarded_app(per_min=5))
    codes = [client.get("/api/ping").status_code for _ in range(7)]
    assert codes[:5] == [200] * 5
    assert codes[5:] == [429, 429]
    assert client.post("/api/stop").status_code == 200  # never rate limited


def test_host_with_port_and_ipv6_forms() -> None:
    client = TestClient(guarded_app())
    assert client.get("/api/ping", headers={"Host": "127.0.0.1:8080"}).status_code == 200
    assert client.get("/api/ping", headers={"Host": "localhost:1"}).status_code == 200
    assert client.get("/api/ping", headers={"Host": "127.0.0.1.evil:80"}).status_code == 400
    assert client.get("/api/ping", headers={"Host": ""}).status_code == 400


def test_websocket_from_a_foreign_origin_is_closed() -> None:
    sent: list[dict[str, Any]] = []

    async def receive() -> dict[str, Any]:
        return {"type": "websocket.connect"}

    async def send(message: Any) -> None:
        sent.append(dict(message))

    scope = {
        "type": "websocket",
        "path": "/ws",
        "headers": [(b"host", b"127.0.0.1:8080"), (b"origin", b"http://evil.example")],
        "client": ("127.0.0.1", 5),
    }
    asyncio.run(guarded_app()(scope, receive, send))
    assert sent == [{"type": "websocket.close", "code": 1008}]


def test_streamed_body_over_the_limit_is_413() -> None:
    client = TestClient(guarded_app())

    def chunks() -> Any:
        yield b"x" * 80
        yield b"x" * 80  # no Content-Length: counted as it streams

    assert client.post("/api/echo", content=b"x" * 80).json() == {"bytes": 80}
    assert client.post("/api/echo", content=chunks()).status_code == 413
    assert client.post("/api/echo", content=b"x" * 200).status_code == 413


def test_sessions_and_csrf() -> None:
    users = (
        UserConfig(name="a", password="pw"),
        UserConfig(name="s", role="supervisor", password="x"),
    )
    sessions = Sessions(users, ttl_s=60)
    assert sessions.check("a", "nope") is None
    assert sessions.check("nobody", "pw") is None
    user = sessions.check("a", "pw")
    assert user is not None
    s = sessions.login(user)
    assert sessions.get(s.token) == s
    assert csrf_ok(s, s.csrf)
    assert not csrf_ok(s, None)
    assert not csrf_ok(s, "x")
    sessions.logout(s.token)
    assert sessions.get(s.token) is None
