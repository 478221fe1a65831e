"""The package version, in one place (``pyproject.toml`` reads it; the package
root re-exports it, and core modules read it here without importing the root)."""

__version__ = "0.1.0"
