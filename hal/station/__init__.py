"""hal/station: the real station's person: the kiosk's screen and buttons, a microphone
and a speaker, as one device."""
