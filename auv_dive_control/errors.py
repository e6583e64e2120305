"""Errors raised by the controller core."""
from __future__ import annotations

__all__ = ['ParameterError']


class ParameterError(ValueError):
    """
    A controller parameter (or parameter file) is missing, mistyped or out of range.

    The message always names the parameter and the allowed range or values.
    """
