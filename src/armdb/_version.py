"""The package version (one place; armdb.__version__ re-exports it)."""

__version__ = "0.1.0"
