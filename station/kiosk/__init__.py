"""The kiosk operator station: a FastAPI app on the live cell (docs/kiosk.md).

Modules: ``config`` (TOML), ``security`` (sessions, CSRF, Host/Origin, limits),
``live`` (the tree ticked in real time), ``speech`` (TTS / STT), ``app`` (routes),
``server`` (uvicorn + the cell), ``bench`` (STOP latency).
"""
