"""Monte Carlo robustness campaigns over plant uncertainty (headless core, no DDS)."""
from __future__ import annotations

from .errors import CampaignConfigError, CampaignError, StorageError
from .runner import RunOutcome, RunTask, run_campaign
from .spec import CampaignSpec, load_campaign

__all__ = ['CampaignConfigError', 'CampaignError', 'CampaignSpec', 'RunOutcome', 'RunTask',
           'StorageError', 'load_campaign', 'run_campaign']
