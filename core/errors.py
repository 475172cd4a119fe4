"""Exceptions shared by the core modules."""


class Cancelled(Exception):
    """Raised when a progress callback asked the computation to stop."""
