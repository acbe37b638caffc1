"""gymnasium environments, one per benchmark system, on the same compiled plant code as the
closed loops (each system module's ``advance``-style numba functions), with the reference
cards' observation, action, reward, termination and reset randomisation (card §6).

``make_env(system, **options)`` builds one by system name (``"wtk"``, ...);
:data:`ENVIRONMENTS` lists them.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym

from stlfalsify.errors import UnknownNameError
from stlfalsify.rl.envs.wtk import WaterTankEnv

#: System name -> environment class.
ENVIRONMENTS: dict[str, Callable[..., gym.Env]] = {"wtk": WaterTankEnv}


def make_env(system: str, **options: Any) -> gym.Env:
    """The environment of ``system`` (``options`` go to its constructor)."""
    if system not in ENVIRONMENTS:
        raise UnknownNameError("DRL environment", system, ENVIRONMENTS)
    return ENVIRONMENTS[system](**options)


__all__ = ["ENVIRONMENTS", "WaterTankEnv", "make_env"]
