"""station: the `shelfmate` CLI, later the kiosk web app and the shift runner.

Wires config -> HAL -> tree. May import every other package; nothing imports it.
"""
