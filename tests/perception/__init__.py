"""Perception tests."""
