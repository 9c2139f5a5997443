"""Blender-side tests (a package, so its conftest does not shadow tests/conftest.py)."""
