"""Campaign configuration files (TOML): loading and validation.

A campaign config names the benchmarks (ids or globs), the specs, the solvers and the
trial settings of a grid of falsification runs; see ``docs/campaigns.md`` for the keys.
Every mistake raises :class:`CampaignConfigError` naming the file and the offending key
(``solvers.sa.falsified_if``), so a typo never silently changes a campaign.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stlfalsify.errors import StlFalsifyError

#: Violation rules a solver entry may name (``falsify(..., falsified_if=...)``).
FALSIFIED_IF = ("lt0", "le0")

_TOP_KEYS = (
    "name",
    "output",
    "benchmarks",
    "skip_missing",
    "spec",
    "specs",
    "solvers",
    "trials",
    "budget",
    "seed",
)
_SOLVER_KEYS = ("optimizer", "falsified_if", "spec", "specs", "options", "batch")


class CampaignConfigError(StlFalsifyError, ValueError):
    """A campaign config that cannot be read or does not validate."""


@dataclass(frozen=True)
class SolverConfig:
    """One solver column of a campaign.

    ``name`` labels the column (the key under ``[solvers]``); ``optimizer`` is the
    optimiser it runs (default: ``name``); ``spec`` and ``specs`` (benchmark glob ->
    spec) override the campaign's spec for this solver; ``options`` go to the optimiser,
    ``batch`` caps the simulations per call.
    """

    name: str
    optimizer: str
    falsified_if: str = "lt0"
    spec: str | None = None
    specs: tuple[tuple[str, str], ...] = ()
    options: Mapping[str, Any] = field(default_factory=dict)
    batch: int | None = None


@dataclass(frozen=True)
class CampaignConfig:
    """A validated campaign config (see :func:`load_config`)."""

    name: str
    output: Path
    benchmarks: tuple[str, ...]
    solvers: tuple[SolverConfig, ...]
    trials: int
    budget: int = 300
    seed: int = 0
    spec: str = "S1"
    specs: tuple[tuple[str, str], ...] = ()
    skip_missing: bool = False
    source: Mapping[str, Any] = field(default_factory=dict, compare=False)
    path: Path | None = field(default=None, compare=False)


def load_config(path: str | Path) -> CampaignConfig:
    """Read and validate the TOML campaign config at ``path``."""
    tomllib = _toml_module()
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise CampaignConfigError(f"cannot read campaign config {path}: {err.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise CampaignConfigError(f"{path}: not valid TOML: {err}") from None
    return parse_config(data, where=str(path), default_name=path.stem, path=path)


def _toml_module() -> Any:
    """``tomllib`` (Python >= 3.11), else its ``tomli`` backport (a dependency on 3.10)."""
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    return tomllib


def parse_config(
    data: Mapping[str, Any],
    *,
    where: str = "config",
    default_name: str = "campaign",
    path: Path | None = None,
) -> CampaignConfig:
    """Validate the parsed TOML table ``data``; ``where`` names it in the errors."""
    check = _Checker(where)
    check.keys(data, _TOP_KEYS, "")
    name = check.string(data, "name", default=default_name)
    benchmarks = check.string_list(data, "benchmarks", required=True)
    if not benchmarks:
        raise check.error("benchmarks", "lists no benchmark")
    trials = check.integer(data, "trials", required=True, minimum=1)
    solvers = _parse_solvers(check, data)
    return CampaignConfig(
        name=name,
        output=Path(check.string(data, "output", default=f"results/{name}")),
        benchmarks=tuple(benchmarks),
        solvers=solvers,
        trials=trials,
        budget=check.integer(data, "budget", default=300, minimum=1),
        seed=check.integer(data, "seed", default=0, minimum=0),
        spec=check.string(data, "spec", default="S1"),
        specs=check.glob_table(data, "specs"),
        skip_missing=check.boolean(data, "skip_missing", default=False),
        source=dict(data),
        path=path,
    )


def _parse_solvers(check: _Checker, data: Mapping[str, Any]) -> tuple[SolverConfig, ...]:
    from stlfalsify.optimizers import list_optimizers

    raw = data.get("solvers")
    if raw is None:
        raise check.error("solvers", "is required (a list of names or a table of solvers)")
    if isinstance(raw, list):
        if not all(isinstance(s, str) for s in raw):
            raise check.error("solvers", "must list solver names (strings)")
        raw = {s: {} for s in raw}
    if not isinstance(raw, dict) or not raw:
        raise check.error("solvers", "must be a non-empty list of names or table of solvers")
    known = list_optimizers()
    solvers = []
    for label, entry in raw.items():
        prefix = f"solvers.{label}"
        if not isinstance(entry, dict):
            raise check.error(prefix, "must be a table")
        check.keys(entry, _SOLVER_KEYS, prefix)
        optimizer = check.string(entry, "optimizer", default=label, prefix=prefix)
        if optimizer not in known and not optimizer.startswith("ng:"):
            key = f"{prefix}.optimizer" if "optimizer" in entry else prefix
            raise check.error(
                key,
                f"unknown optimiser {optimizer!r}; choose one of: {', '.join(known)}, ng:<Name>",
            )
        falsified_if = check.string(entry, "falsified_if", default="lt0", prefix=prefix)
        if falsified_if not in FALSIFIED_IF:
            raise check.error(
                f"{prefix}.falsified_if", f"must be 'lt0' (Breach) or 'le0' (S-TaLiRo), got "
                f"{falsified_if!r}"
            )  # fmt: skip
        options = entry.get("options", {})
        if not isinstance(options, dict):
            raise check.error(f"{prefix}.options", "must be a table of optimiser options")
        batch = check.integer(entry, "batch", default=None, minimum=1, prefix=prefix)
        solvers.append(
            SolverConfig(
                name=label,
                optimizer=optimizer,
                falsified_if=falsified_if,
                spec=check.string(entry, "spec", default=None, prefix=prefix),
                specs=check.glob_table(entry, "specs", prefix=prefix),
                options=dict(options),
                batch=batch,
            )
        )
    return tuple(solvers)


class _Checker:
    """Typed look-ups in a TOML table whose errors name the file and the dotted key."""

    def __init__(self, where: str) -> None:
        self.where = where

    def error(self, key: str, problem: str) -> CampaignConfigError:
        return CampaignConfigError(f"{self.where}: key '{key}' {problem}")

    def keys(self, table: Mapping[str, Any], allowed: tuple[str, ...], prefix: str) -> None:
        for key in table:
            if key not in allowed:
                dotted = f"{prefix}.{key}" if prefix else key
                raise self.error(dotted, f"is not a known key; known keys: {', '.join(allowed)}")

    def _get(self, table: Mapping[str, Any], key: str, prefix: str, required: bool) -> Any:
        if key not in table and required:
            raise self.error(_dotted(prefix, key), "is required")
        return table.get(key)

    def string(
        self, table: Mapping[str, Any], key: str, *, default: Any = None, prefix: str = ""
    ) -> Any:
        value = table.get(key, default)
        if value is not default and not (isinstance(value, str) and value):
            raise self.error(_dotted(prefix, key), f"must be a non-empty string, got {value!r}")
        return value

    def string_list(
        self, table: Mapping[str, Any], key: str, *, required: bool = False, prefix: str = ""
    ) -> list[str]:
        value = self._get(table, key, prefix, required)
        if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
            raise self.error(_dotted(prefix, key), f"must be a list of strings, got {value!r}")
        return value

    def integer(
        self,
        table: Mapping[str, Any],
        key: str,
        *,
        default: int | None = None,
        required: bool = False,
        minimum: int,
        prefix: str = "",
    ) -> Any:
        value = self._get(table, key, prefix, required)
        if value is None:
            return default
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise self.error(
                _dotted(prefix, key), f"must be an integer >= {minimum}, got {value!r}"
            )
        return value

    def boolean(self, table: Mapping[str, Any], key: str, *, default: bool) -> bool:
        value = table.get(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, got {value!r}")
        return value

    def glob_table(
        self, table: Mapping[str, Any], key: str, *, prefix: str = ""
    ) -> tuple[tuple[str, str], ...]:
        value = table.get(key, {})
        if not isinstance(value, dict) or not all(isinstance(v, str) and v for v in value.values()):
            raise self.error(
                _dotted(prefix, key), "must be a table of benchmark glob = spec (strings)"
            )
        return tuple(value.items())


def _dotted(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key
