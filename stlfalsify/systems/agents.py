"""Trained DRL agents shipped with the package: ``systems/weights/<id>.npz`` + ``<id>.json``.

The ``.npz`` holds an :class:`~stlfalsify.systems.controllers.mlp.MLP`'s arrays and a check
set: observations ``check_obs`` and the actions the *torch* policy gave for them at export
time (``check_act``), so a test without torch can verify the compiled network against the
network that was trained. The ``.json`` sidecar records how the agent was made (algorithm,
steps, seed, final mean episode reward, library versions, wall time, the CLI command that
reproduces it). Reading them needs numpy only.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from stlfalsify.errors import UnknownNameError
from stlfalsify.systems.controllers.mlp import MLP
from stlfalsify.systems.registry import BenchmarkFactory, register

#: The folder of the shipped agents.
WEIGHTS_DIR = Path(str(resources.files("stlfalsify.systems"))) / "weights"

_ARRAYS = ("weights", "biases", "dims", "activations", "obs_mean", "obs_inv_std", "low", "high")


def save_agent(
    path: str | Path,
    net: MLP,
    metadata: dict[str, Any],
    check_obs: NDArray[np.float64],
    check_act: NDArray[np.float64],
) -> Path:
    """Write ``<path>.npz`` (arrays and check set) and ``<path>.json`` (``metadata``).

    ``path`` may end in ``.npz`` or carry no suffix. Returns the ``.npz`` path.
    """
    path = Path(path).with_suffix("")
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(
        path.with_suffix(".npz"),
        **{name: getattr(net, name) for name in _ARRAYS},
        obs_clip=np.float64(net.obs_clip),
        post=np.int64(net.post),
        table=net.table,
        check_obs=np.asarray(check_obs, dtype=np.float64),
        check_act=np.asarray(check_act, dtype=np.float64),
    )
    path.with_suffix(".json").write_text(json.dumps(metadata, indent=2, sort_keys=True) + "\n")
    return path.with_suffix(".npz")


def read_agent(path: str | Path) -> tuple[MLP, dict[str, Any], dict[str, NDArray[np.float64]]]:
    """``(net, metadata, check)`` from ``<path>.npz`` / ``.json``; ``check`` has the keys
    ``"obs"`` and ``"act"``."""
    path = Path(path).with_suffix("")
    with np.load(path.with_suffix(".npz")) as z:
        net = MLP(
            **{name: z[name].copy() for name in _ARRAYS},
            obs_clip=float(z["obs_clip"]),
            post=int(z["post"]),
            table=z["table"].copy(),
        )
        check = {"obs": z["check_obs"].copy(), "act": z["check_act"].copy()}
    meta_path = path.with_suffix(".json")
    metadata = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    return net, metadata, check


def available_agents() -> list[str]:
    """Ids of the shipped agents (e.g. ``"wtk-ddpg"``), sorted."""
    return sorted(p.stem for p in WEIGHTS_DIR.glob("*.npz"))


def algorithm_name(agent_id: str) -> str:
    """The algorithm of ``agent_id`` as the paper writes it: ``"acc-td3"`` -> ``"TD3"``."""
    return agent_id.split("-")[1].upper()


def register_trained(
    entries: Mapping[str, BenchmarkFactory], *, needs: Iterable[str] | None = None
) -> list[str]:
    """Register each entry (id -> factory) whose trained agents ship, and return their ids.

    An entry needs the agents ``needs`` (a hybrid: the agents it combines), or by default
    the agent of its own id (a DRL entry): without their weights it stays unregistered.
    """
    shipped = set(available_agents())
    registered = []
    for entry_id, factory in entries.items():
        if shipped.issuperset([entry_id] if needs is None else needs):
            register(entry_id, factory)
            registered.append(entry_id)
    return registered


def load_agent(agent_id: str) -> tuple[MLP, dict[str, Any]]:
    """The shipped agent ``agent_id``'s network and sidecar metadata.

    Raises :class:`~stlfalsify.errors.UnknownNameError` (listing the shipped ones) when no
    weights exist for ``agent_id``.
    """
    if not (WEIGHTS_DIR / f"{agent_id}.npz").exists():
        raise UnknownNameError("agent", agent_id, available_agents())
    net, metadata, _ = read_agent(WEIGHTS_DIR / agent_id)
    return net, metadata
