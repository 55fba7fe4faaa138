"""The package version: one definition, read by the provenance, the exports and ``--version``."""

__version__ = "0.1.0"
