"""Errors raised by the campaign package."""
from __future__ import annotations


class CampaignError(Exception):
    """Base class of every campaign error."""


class CampaignConfigError(CampaignError, ValueError):
    """A campaign file is invalid; the message names the offending key."""


class StorageError(CampaignError):
    """An output directory cannot be used (e.g. it holds a different campaign)."""
