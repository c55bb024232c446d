"""The package version (its own module, so that scenes need not import the package root)."""

__version__ = "0.3.0"
