"""Running the kiosk: the live cell, speech and the web server together.

:class:`KioskServer` starts the cell, the TTS thread and uvicorn (in a thread,
on the configured or a free port) and stops all three; ``shelfmate station``,
the STOP benchmark and the browser tests use it.
"""

from __future__ import annotations

import socket
import threading
import time
from dataclasses import replace

import uvicorn

from perception.perceive import Perceiver
from station.kiosk.app import create_app, guarded
from station.kiosk.config import StationConfig
from station.kiosk.live import LiveStation, StationError
from station.kiosk.speech import KioskSpeech


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class KioskServer:
    """The station's parts, started and stopped together (a context manager)."""

    def __init__(self, config: StationConfig, *, perceiver: Perceiver | None = None) -> None:
        if config.bind.port == 0:
            config = replace(config, bind=replace(config.bind, port=free_port(config.bind.host)))
        self.config = config
        self.speech = KioskSpeech(config)
        self.station = LiveStation(config, perceiver=perceiver, on_said=self.speech.say)
        self.app = create_app(config, self.station, self.speech)
        self._server = uvicorn.Server(
            uvicorn.Config(
                guarded(self.app, config),
                host=config.bind.host,
                port=config.bind.port,
                log_level="warning",
                access_log=False,
                lifespan="off",
                ws="none",
            )
        )
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        return f"http://{self.config.bind.host}:{self.config.bind.port}"

    def start(self, timeout_s: float = 120.0) -> None:
        self.speech.start()
        self.station.start(timeout_s)
        self._thread = threading.Thread(target=self._server.run, name="kiosk-http", daemon=True)
        self._thread.start()
        deadline = time.monotonic() + 20.0
        while not self._server.started:
            if time.monotonic() > deadline or not self._thread.is_alive():
                self.close()
                raise StationError(f"the web server did not start on {self.url}")
            time.sleep(0.02)

    def serve_forever(self) -> None:
        """Start the cell and speech, then serve in this thread until Ctrl-C."""
        self.speech.start()
        self.station.start()
        try:
            self._server.run()
        finally:
            self.station.close()
            self.speech.close()

    def close(self) -> None:
        self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout=10)
        self.station.close()
        self.speech.close()

    def __enter__(self) -> KioskServer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
