"""Atomic writes for the studies layer (the implementation lives in :mod:`toolkit.fileio`)."""

from toolkit.fileio import write_atomic, write_bytes_atomic, write_text_atomic

__all__ = ["write_atomic", "write_bytes_atomic", "write_text_atomic"]
