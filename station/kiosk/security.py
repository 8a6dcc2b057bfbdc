"""Who may do what at the kiosk: passwords, sessions, CSRF, Host/Origin checks, limits.

- Passwords: PBKDF2-SHA256 hashes (``hash_password``); plain passwords only for the
  simulated backend's development users.
- Sessions: a random token in an HttpOnly, SameSite=Strict cookie; each session has
  its own CSRF token, which every state-changing request must send in the
  ``X-CSRF-Token`` header (compared in constant time).
- :class:`GuardMiddleware` (pure ASGI, before routing): the Host header must be in
  the allow-list (against DNS rebinding), a browser's Origin on a state-changing
  request or a WebSocket must be one of those hosts, bodies are limited in size
  (Content-Length and streamed bytes), and each client is rate limited.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import secrets
import threading
import time
from collections import deque
from collections.abc import Awaitable, Callable, MutableMapping
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

from station.kiosk.config import UserConfig

COOKIE = "shelfmate_session"
CSRF_HEADER = "x-csrf-token"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
_ITERATIONS = 200_000

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


def hash_password(password: str, *, salt: bytes | None = None) -> str:
    """``pbkdf2_sha256$iterations$salt$hash`` for the config's ``password_hash``."""
    salt = salt or secrets.token_bytes(16)
    digest = hashlib.pbkdf2_hmac("sha256", password.encode(), salt, _ITERATIONS)
    return f"pbkdf2_sha256${_ITERATIONS}${salt.hex()}${digest.hex()}"


def verify_password(user: UserConfig, password: str) -> bool:
    if user.password:
        return hmac.compare_digest(user.password.encode(), password.encode())
    try:
        algo, iterations, salt, digest = user.password_hash.split("$")
    except ValueError:
        return False
    if algo != "pbkdf2_sha256":
        return False
    got = hashlib.pbkdf2_hmac("sha256", password.encode(), bytes.fromhex(salt), int(iterations))
    return hmac.compare_digest(got.hex(), digest)


@dataclass(frozen=True)
class Session:
    token: str
    user: str
    role: str
    csrf: str
    expires: float


class Sessions:
    """Logged-in sessions (in memory: a restart logs everybody out)."""

    def __init__(self, users: tuple[UserConfig, ...], ttl_s: float) -> None:
        self.users = {u.name: u for u in users}
        self.ttl_s = ttl_s
        self._sessions: dict[str, Session] = {}
        self._lock = threading.Lock()

    def check(self, name: str, password: str) -> UserConfig | None:
        """The user when the password is theirs (the same work for unknown names)."""
        user = self.users.get(name)
        if user is None:
            verify_password(UserConfig(name="-", password_hash=hash_password("-")), password)
            return None
        return user if verify_password(user, password) else None

    def login(self, user: UserConfig) -> Session:
        s = Session(
            token=secrets.token_urlsafe(32),
            user=user.name,
            role=user.role,
            csrf=secrets.token_urlsafe(32),
            expires=time.monotonic() + self.ttl_s,
        )
        with self._lock:
            self._sessions[s.token] = s
        return s

    def get(self, token: str | None) -> Session | None:
        if not token:
            return None
        with self._lock:
            s = self._sessions.get(token)
            if s is not None and s.expires < time.monotonic():
                del self._sessions[token]
                return None
            return s

    def logout(self, token: str) -> None:
        with self._lock:
            self._sessions.pop(token, None)


def csrf_ok(session: Session, header: str | None) -> bool:
    return header is not None and hmac.compare_digest(session.csrf, header)


class RateLimiter:
    """At most ``per_min`` requests per client in any 60 s window."""

    def __init__(self, per_min: int) -> None:
        self.per_min = per_min
        self._hits: dict[str, deque[float]] = {}
        self._lock = threading.Lock()

    def allow(self, client: str) -> bool:
        now = time.monotonic()
        with self._lock:
            q = self._hits.setdefault(client, deque())
            while q and q[0] < now - 60.0:
                q.popleft()
            if len(q) >= self.per_min:
                return False
            q.append(now)
            return True


def _header(scope: Scope, name: bytes) -> str | None:
    for k, v in scope.get("headers", []):
        if k.lower() == name:
            return str(v.decode("latin-1"))
    return None


def _host_only(value: str) -> str:
    if value.startswith("["):
        return value.split("]", maxsplit=1)[0] + "]"
    return value.rsplit(":", 1)[0] if value.count(":") == 1 else value


class GuardMiddleware:
    """Host allow-list, Origin check, body size limit and rate limit, before any route."""

    def __init__(
        self,
        app: ASGIApp,
        *,
        allowed_hosts: set[str],
        max_body_bytes: int,
        limiter: RateLimiter,
        exempt_paths: tuple[str, ...] = ("/api/stop",),
    ) -> None:
        self.app = app
        self.allowed_hosts = allowed_hosts
        self.max_body_bytes = max_body_bytes
        self.limiter = limiter
        #: Never rate limited: the STOP button must always get through.
        self.exempt_paths = exempt_paths

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        host = _host_only(_header(scope, b"host") or "")
        if host not in self.allowed_hosts:
            await self._reject(scope, send, 400, f"host {host!r} is not allowed")
            return
        origin = _header(scope, b"origin")
        method = scope.get("method", "GET")
        if (
            (scope["type"] == "websocket" or method not in SAFE_METHODS)
            and origin is not None
            and _host_only(urlsplit(origin).netloc) not in self.allowed_hosts
        ):
            await self._reject(scope, send, 403, f"origin {origin!r} is not allowed")
            return
        client = (scope.get("client") or ("?", 0))[0]
        if scope.get("path") not in self.exempt_paths and not self.limiter.allow(client):
            await self._reject(scope, send, 429, "too many requests")
            return
        if scope["type"] == "http":
            length = _header(scope, b"content-length")
            if length is not None and (not length.isdigit() or int(length) > self.max_body_bytes):
                await self._reject(scope, send, 413, "request body too large")
                return
            receive = self._limited(receive)
        await self.app(scope, receive, send)

    def _limited(self, receive: Receive) -> Receive:
        seen = 0

        async def wrapped() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_body_bytes:
                    raise BodyTooLarge
            return message

        return wrapped

    async def _reject(self, scope: Scope, send: Send, status: int, detail: str) -> None:
        if scope["type"] == "websocket":
            await send({"type": "websocket.close", "code": 1008})
            return
        body = json.dumps({"detail": detail}).encode()
        await send(
            {
                "type": "http.response.start",
                "status": status,
                "headers": [
                    (b"content-type", b"application/json"),
                    (b"content-length", str(len(body)).encode()),
                ],
            }
        )
        await send({"type": "http.response.body", "body": body})


class BodyTooLarge(Exception):
    """A streamed body went past the limit (answered 413 by the app's handler)."""
