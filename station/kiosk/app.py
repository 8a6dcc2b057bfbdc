"""The kiosk web app (FastAPI): pages, the JSON API, the camera view, speech.

Every asset is served from ``station/kiosk/static`` (no CDN). The page polls
``GET /api/state`` (~3 Hz) and ``GET /api/view.jpg`` (~5 Hz). State-changing
requests need a session cookie (401 without) and the session's CSRF token in
``X-CSRF-Token`` (403 without); resuming after a stop needs a supervisor
(their session, or their name and password typed at the kiosk). See
:mod:`station.kiosk.security` for the Host, Origin, size and rate checks.

No ``from __future__ import annotations`` here: FastAPI evaluates the routes'
annotations, which name dependency aliases local to :func:`create_app`.
"""

import asyncio
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal

from fastapi import Depends, FastAPI, HTTPException, Request, Response
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, RedirectResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, Field

from hal.errors import HalError
from interaction.errors import InteractionError
from interaction.parser import parse
from interaction.types import Intent
from logbook.errors import LogbookError
from station.kiosk.config import StationConfig
from station.kiosk.live import LiveStation, StationError, render_view
from station.kiosk.security import (
    COOKIE,
    CSRF_HEADER,
    BodyTooLarge,
    GuardMiddleware,
    RateLimiter,
    Session,
    Sessions,
    csrf_ok,
)
from station.kiosk.speech import KioskSpeech, SpeechError

STATIC = Path(__file__).parent / "static"
CSP = (
    "default-src 'self'; img-src 'self' data: blob:; media-src 'self' blob:; "
    "style-src 'self'; script-src 'self'; connect-src 'self'; frame-ancestors 'none'; "
    "form-action 'self'; base-uri 'none'"
)
REPORT_CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'; frame-ancestors 'self'"
LOG_NAME = re.compile(r"^[A-Za-z0-9_.-]+\.mcap$")


# --- models (the OpenAPI document) ----------------------------------------------------
class ErrorOut(BaseModel):
    detail: str


class LoginIn(BaseModel):
    name: str = Field(min_length=1, max_length=64)
    password: str = Field(min_length=1, max_length=256)


class SessionOut(BaseModel):
    user: str
    role: Literal["operator", "supervisor"]
    csrf: str


class CommandIn(BaseModel):
    text: str = Field(min_length=1, max_length=500)


class ResumeIn(BaseModel):
    """A supervisor's name and password when the session is an operator's."""

    name: str | None = Field(default=None, max_length=64)
    password: str | None = Field(default=None, max_length=256)


class TaskIn(BaseModel):
    """Which task the person answers; the fields given must match the current task."""

    box: int | None = Field(default=None, ge=0, le=10_000)
    kind: Literal["extract", "hold"] | None = None


class Ack(BaseModel):
    ok: bool
    message: str


class StopOut(BaseModel):
    ok: bool
    message: str
    stop_ms: float


class SpeechOut(BaseModel):
    understood: bool
    text: str | None
    reason: str
    audio_s: float
    decode_s: float


class DialogueOut(BaseModel):
    seq: int
    t_s: float
    kind: str
    text: str
    source: str


class HazardOut(BaseModel):
    kind: str
    message: str


class TaskOut(BaseModel):
    kind: str
    box: int
    since_s: float


class PersonStepOut(BaseModel):
    step: int
    action: str
    box: int
    state: Literal["current", "done", "refused", "waiting"]


class PlanStepOut(BaseModel):
    step: int
    agent: str
    action: str
    box: int
    after: list[int]


class PlanOut(BaseModel):
    kind: str
    target: int | None
    steps: list[PlanStepOut]
    sequence: list[int]
    support: list[int]
    edges: list[list[int]]
    why: str
    makespan_s: float


class StateOut(BaseModel):
    running: bool
    t_s: float
    tick: int
    tip: str
    feedback: str
    stopped: bool
    hazards: list[HazardOut]
    #: null: the arm's state cannot be read (not "not moving").
    arm_moving: bool | None
    dialogue: list[DialogueOut]
    task: TaskOut | None
    person_steps: list[PersonStepOut]
    plan: PlanOut | None
    boxes: list[int]
    audio: list[int]
    frame_seq: int | None
    user: str
    role: str


class LogOut(BaseModel):
    name: str
    bytes: int
    modified: float
    recording: bool


class LogsOut(BaseModel):
    log_dir: str | None
    logs: list[LogOut]


ERRORS: dict[int | str, dict[str, Any]] = {
    401: {"model": ErrorOut, "description": "no valid session"},
    403: {"model": ErrorOut, "description": "missing CSRF token or role"},
}


def create_app(  # noqa: PLR0915 (one closure per route)
    config: StationConfig,
    station: LiveStation,
    speech: KioskSpeech | None = None,
) -> FastAPI:
    """The app, driving ``station`` (started and closed by the caller or the lifespan)."""
    sessions = Sessions(config.users, config.limits.session_ttl_s)
    speech = speech or KioskSpeech(config)
    app = FastAPI(
        title="shelfmate kiosk",
        version="1",
        description="Operator station of shelfmate (a software stop, not a safety-rated one).",
    )
    app.state.station, app.state.sessions, app.state.speech = station, sessions, speech
    reports: dict[tuple[str, float], str] = {}

    # --- dependencies ------------------------------------------------------------------
    def session(request: Request) -> Session:
        s = sessions.get(request.cookies.get(COOKIE))
        if s is None:
            raise HTTPException(401, "log in first")
        return s

    def changing(request: Request, s: Annotated[Session, Depends(session)]) -> Session:
        if not csrf_ok(s, request.headers.get(CSRF_HEADER)):
            raise HTTPException(403, "missing or wrong CSRF token (X-CSRF-Token)")
        return s

    Auth = Annotated[Session, Depends(session)]
    Change = Annotated[Session, Depends(changing)]

    @app.exception_handler(BodyTooLarge)
    async def _too_large(request: Request, exc: BodyTooLarge) -> JSONResponse:
        return JSONResponse({"detail": "request body too large"}, status_code=413)

    @app.middleware("http")
    async def _headers(request: Request, call_next: Callable[[Request], Any]) -> Response:
        response: Response = await call_next(request)
        if "content-security-policy" not in response.headers:
            response.headers["content-security-policy"] = CSP
        response.headers["x-content-type-options"] = "nosniff"
        response.headers["referrer-policy"] = "no-referrer"
        response.headers.setdefault("cache-control", "no-store")
        return response

    # --- pages ---------------------------------------------------------------------------
    def _page(request: Request, name: str) -> Response:
        if sessions.get(request.cookies.get(COOKIE)) is None:
            return RedirectResponse("/login", status_code=303)
        return FileResponse(STATIC / name, media_type="text/html")

    @app.get("/", include_in_schema=False)
    def index(request: Request) -> Response:
        return _page(request, "index.html")

    @app.get("/history", include_in_schema=False)
    def history(request: Request) -> Response:
        return _page(request, "history.html")

    @app.get("/login", include_in_schema=False)
    def login_page() -> Response:
        return FileResponse(STATIC / "login.html", media_type="text/html")

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    # --- session ---------------------------------------------------------------------------
    @app.post("/api/login", responses={401: {"model": ErrorOut}})
    def login(body: LoginIn, response: Response) -> SessionOut:
        user = sessions.check(body.name, body.password)
        if user is None:
            raise HTTPException(401, "wrong name or password")
        s = sessions.login(user)
        response.set_cookie(
            COOKIE,
            s.token,
            httponly=True,
            samesite="strict",
            max_age=int(config.limits.session_ttl_s),
            path="/",
        )
        return SessionOut(user=s.user, role=s.role, csrf=s.csrf)  # type: ignore[arg-type]

    @app.get("/api/session", responses=ERRORS)
    def whoami(s: Auth) -> SessionOut:
        return SessionOut(user=s.user, role=s.role, csrf=s.csrf)  # type: ignore[arg-type]

    @app.post("/api/logout", responses=ERRORS)
    def logout(s: Change, response: Response) -> Ack:
        sessions.logout(s.token)
        response.delete_cookie(COOKIE, path="/")
        return Ack(ok=True, message="logged out")

    # --- the live cell -------------------------------------------------------------------
    @app.get("/api/state", responses=ERRORS)
    def state(s: Auth) -> StateOut:
        snap = station.snapshot()
        return StateOut(
            running=snap.running,
            t_s=round(snap.t_s, 2),
            tick=snap.tick,
            tip=snap.tip,
            feedback=snap.feedback,
            stopped=bool(snap.hazards),
            hazards=[HazardOut(**h) for h in snap.hazards],
            arm_moving=snap.arm_moving,
            dialogue=[DialogueOut(**d) for d in snap.dialogue],
            task=None if snap.task is None else TaskOut(**snap.task),
            person_steps=[PersonStepOut(**p) for p in snap.person_steps],
            plan=None if snap.plan is None else PlanOut(**snap.plan),
            boxes=[] if snap.scene is None else snap.scene.ids(),
            audio=speech.ready(),
            frame_seq=None if snap.frame is None else snap.frame.seq,
            user=s.user,
            role=s.role,
        )

    @app.get(
        "/api/view.jpg",
        responses={**ERRORS, 200: {"content": {"image/jpeg": {}}, "description": "JPEG"}},
        response_class=Response,
    )
    def view(s: Auth) -> Response:
        return Response(render_view(station.snapshot()), media_type="image/jpeg")

    def _resume_words(text: str, s: Session) -> None:
        # "resume" typed or said reaches the tree's input behaviour, which resumes:
        # the supervisor rule must hold for words too.
        if s.role != "supervisor" and parse(text).intent is Intent.RESUME:
            raise HTTPException(403, "resuming after a stop needs a supervisor")

    @app.post("/api/command", responses=ERRORS)
    def command(body: CommandIn, s: Change) -> Ack:
        text = body.text.strip()
        if not text:
            raise HTTPException(422, "empty command")
        _resume_words(text, s)
        station.type_text(text)
        return Ack(ok=True, message=f"sent: {text}")

    @app.post("/api/stop", responses=ERRORS)
    async def stop(s: Change) -> StopOut:
        # On the event loop itself, not the thread pool: no queueing behind slow requests.
        t0 = time.perf_counter()
        station.stop()
        dt = (time.perf_counter() - t0) * 1e3
        return StopOut(ok=True, message="software stop: the arm was told to stop", stop_ms=dt)

    @app.post("/api/resume", responses={**ERRORS, 409: {"model": ErrorOut}})
    def resume(body: ResumeIn, s: Change) -> Ack:
        if s.role != "supervisor":
            sup = sessions.check(body.name or "", body.password or "") if body.name else None
            if sup is None or sup.role != "supervisor":
                raise HTTPException(403, "resuming after a stop needs a supervisor")
        station.resume()
        return Ack(ok=True, message="resume requested (every hazard must be gone)")

    def _task(done: bool, body: TaskIn) -> Ack:
        try:
            task = (
                station.task_done(body.box, body.kind)
                if done
                else station.task_cant(body.box, body.kind)
            )
        except (HalError, StationError) as e:
            raise HTTPException(409, str(e)) from e
        verb = "done" if done else "not possible"
        return Ack(ok=True, message=f"{task.kind} box {task.box_id}: {verb}")

    task_errors = {**ERRORS, 409: {"model": ErrorOut, "description": "no such task"}}

    @app.post("/api/task/done", responses=task_errors)
    def task_done(body: TaskIn, s: Change) -> Ack:
        return _task(True, body)

    @app.post("/api/task/cant", responses=task_errors)
    def task_cant(body: TaskIn, s: Change) -> Ack:
        return _task(False, body)

    # --- speech ----------------------------------------------------------------------------
    @app.post(
        "/api/speech",
        responses={
            **ERRORS,
            413: {"model": ErrorOut},
            422: {"model": ErrorOut},
            503: {"model": ErrorOut},
        },
        openapi_extra={
            "requestBody": {
                "required": True,
                "content": {"audio/wav": {"schema": {"type": "string", "format": "binary"}}},
            }
        },
    )
    async def hear(request: Request, s: Change) -> SpeechOut:
        data = await request.body()
        snap = station.snapshot()
        ids = None if snap.scene is None else snap.scene.ids()
        try:
            tr = await asyncio.to_thread(speech.transcribe, data, ids)
        except (SpeechError, InteractionError) as e:
            raise HTTPException(422, str(e)) from e
        except (RuntimeError, TimeoutError) as e:  # the STT worker died or hung
            raise HTTPException(503, f"speech recognition is unavailable: {e}") from e
        if tr.understood and tr.text:
            _resume_words(tr.text, s)
            station.speak(tr.text)
        return SpeechOut(
            understood=tr.understood,
            text=tr.text,
            reason=tr.reason,
            audio_s=round(tr.audio_s, 2),
            decode_s=round(tr.decode_s, 2),
        )

    @app.get(
        "/api/audio/{seq}.wav",
        responses={**ERRORS, 404: {"model": ErrorOut}, 200: {"content": {"audio/wav": {}}}},
        response_class=Response,
    )
    def audio(seq: int, s: Auth) -> Response:
        clip = speech.clip(seq)
        if clip is None:
            raise HTTPException(404, f"no audio for sentence {seq}")
        return Response(clip, media_type="audio/wav")

    # --- shift history ---------------------------------------------------------------------
    @app.get("/api/logs", responses=ERRORS)
    def logs(s: Auth) -> LogsOut:
        d = config.log_path
        out: list[LogOut] = []
        if d is not None and d.is_dir():
            current = station.log_path
            for p in sorted(d.glob("*.mcap"), key=lambda p: p.stat().st_mtime, reverse=True):
                st = p.stat()
                out.append(
                    LogOut(
                        name=p.name,
                        bytes=st.st_size,
                        modified=st.st_mtime,
                        recording=current is not None and p.name.startswith(current.stem),
                    )
                )
        return LogsOut(log_dir=None if d is None else str(d), logs=out)

    @app.get(
        "/api/logs/{name}/report",
        responses={**ERRORS, 404: {"model": ErrorOut}, 200: {"content": {"text/html": {}}}},
        response_class=HTMLResponse,
    )
    def report(name: str, s: Auth) -> HTMLResponse:
        d = config.log_path
        if d is None or not LOG_NAME.match(name) or not (d / name).is_file():
            raise HTTPException(404, f"no log {name!r}")
        path = d / name
        key = (name, path.stat().st_mtime)
        if key not in reports:
            from logbook.report import render_html
            from logbook.review import review

            try:
                reports[key] = render_html(review(path))
            except LogbookError as e:
                raise HTTPException(404, f"{name}: {e}") from e
        return HTMLResponse(reports[key], headers={"content-security-policy": REPORT_CSP})

    return app


def guarded(app: FastAPI, config: StationConfig) -> GuardMiddleware:
    """The app behind the Host / Origin / size / rate guard (what uvicorn serves)."""
    return GuardMiddleware(
        app,
        allowed_hosts=config.host_allowed(),
        max_body_bytes=config.limits.max_body_bytes,
        limiter=RateLimiter(config.limits.rate_per_min),
    )
