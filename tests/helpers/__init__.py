"""Test-only helpers shared across the suite (``pythonpath = ["tests"]`` in pyproject.toml).

They write fixture data in real on-disk formats; the library itself only reads those.
"""
