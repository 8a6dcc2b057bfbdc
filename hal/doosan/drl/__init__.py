"""The DRL program that runs on the controller (package data)."""
