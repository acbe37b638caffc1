"""Falsification campaigns: a TOML config of benchmarks x specs x solvers x trials, run on
a local process pool or Dask distributed, with results appended to a resumable JSON-lines
file (``stlfalsify campaign``). See ``docs/campaigns.md``."""

from stlfalsify.campaign.config import (
    CampaignConfig,
    CampaignConfigError,
    SolverConfig,
    load_config,
    parse_config,
)
from stlfalsify.campaign.executors import (
    CampaignError,
    DaskExecutor,
    LocalExecutor,
    make_executor,
)
from stlfalsify.campaign.plan import Plan, TrialSpec, plan_trials, trial_key
from stlfalsify.campaign.runner import Campaign, all_records, execute, prepare
from stlfalsify.campaign.store import RESULTS_FILE, ResultStore, read_records

__all__ = [
    "RESULTS_FILE",
    "Campaign",
    "CampaignConfig",
    "CampaignConfigError",
    "CampaignError",
    "DaskExecutor",
    "LocalExecutor",
    "Plan",
    "ResultStore",
    "SolverConfig",
    "TrialSpec",
    "all_records",
    "execute",
    "load_config",
    "make_executor",
    "parse_config",
    "plan_trials",
    "prepare",
    "read_records",
    "trial_key",
]
