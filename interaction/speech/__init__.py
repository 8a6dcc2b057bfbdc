"""Offline speech: speech-to-text (pocketsphinx, vosk) and text-to-speech (pyttsx3/espeak-ng).

Every SDK is imported inside the backend that needs it.
"""
