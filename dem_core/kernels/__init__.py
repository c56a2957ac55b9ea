"""Jitted building blocks only: no Python-level state, no plugin imports."""
