"""The package version (its one place; read by the build and the command line)."""

__version__ = "0.1.0"
