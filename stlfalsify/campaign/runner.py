"""Running a campaign: plan, skip what the results file holds, run the rest, append.

``prepare`` plans the trials and reads the results file; ``execute`` runs the pending
ones on an executor and appends each record the moment it arrives, so an interrupted
campaign loses at most the trials that were running.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stlfalsify.campaign.config import CampaignConfig, CampaignConfigError
from stlfalsify.campaign.executors import Executor
from stlfalsify.campaign.plan import Plan, TrialSpec, plan_trials
from stlfalsify.campaign.store import RESULTS_FILE, ResultStore


@dataclass(frozen=True)
class Campaign:
    """A planned campaign against its results file."""

    config: CampaignConfig
    plan: Plan
    store: ResultStore
    done: dict[str, dict[str, Any]]
    pending: tuple[TrialSpec, ...]

    @property
    def n_done(self) -> int:
        """Planned trials the results file already holds (and that will not run again)."""
        return len(self.plan.trials) - len(self.pending)


def prepare(
    config: CampaignConfig, output: str | Path | None = None, *, retry_errors: bool = False
) -> Campaign:
    """Plan ``config`` against ``output/results.jsonl`` (default: the config's ``output``).

    A trial the file holds is skipped, unless it raised and ``retry_errors`` is set. A
    stored trial whose solver settings (optimiser, ``falsified_if``, options, batch)
    differ from the config's raises :class:`CampaignConfigError`: its key matches, but it
    is not the same experiment.
    """
    plan = plan_trials(config)
    store = ResultStore(Path(output if output is not None else config.output) / RESULTS_FILE)
    done = store.finished()
    pending = []
    for trial in plan.trials:
        record = done.get(trial.key)
        if record is None or (retry_errors and record.get("error")):
            pending.append(trial)
        elif record.get("settings") != trial.settings:
            raise CampaignConfigError(
                f"{store.path} holds trial {trial.key} with the solver settings "
                f"{record.get('settings')}, but the config asks for {trial.settings}; "
                "use another output folder"
            )
    return Campaign(config, plan, store, done, tuple(pending))


def execute(
    campaign: Campaign,
    executor: Executor,
    on_record: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Run the pending trials of ``campaign`` on ``executor``; return their records in the
    order they finished. Each record is appended to the results file, then passed to
    ``on_record``."""
    records: list[dict[str, Any]] = []
    if not campaign.pending:
        return records
    campaign.store.open(campaign.config.source, executor.description)
    try:
        for record in executor.run(campaign.pending):
            campaign.store.append(record)
            records.append(record)
            if on_record is not None:
                on_record(record)
    finally:
        campaign.store.close()
    return records


def all_records(campaign: Campaign, new: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The records of the planned trials: the stored ones with ``new`` in their place."""
    latest = dict(campaign.done) | {r["key"]: r for r in new}
    return [latest[t.key] for t in campaign.plan.trials if t.key in latest]
