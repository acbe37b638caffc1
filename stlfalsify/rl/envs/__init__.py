"""gymnasium environments, one per benchmark system, on the same compiled plant code as the
closed loops (each system module's numba plant functions), with the reference cards'
observation, action, reward, termination and reset randomisation (card §6).

Every module ``stlfalsify/rl/envs/<system>.py`` defines ``ENV`` (the environment class) and
``RECIPES`` (the training recipes of that system's agents, :mod:`stlfalsify.rl.recipes`); this
package finds them by name. Every environment exposes ``ts``, the agent's sample time (s),
which the training loop uses for time-correlated exploration noise.
``make_env(system, **options)`` builds one.
"""

from __future__ import annotations

import importlib
import pkgutil
from types import ModuleType
from typing import Any

import gymnasium as gym

from stlfalsify.errors import UnknownNameError

#: System name -> its environment module.
ENVIRONMENT_MODULES: dict[str, ModuleType] = {
    info.name: importlib.import_module(f"{__name__}.{info.name}")
    for info in pkgutil.iter_modules(__path__)
}
#: System name -> environment class.
ENVIRONMENTS: dict[str, type[gym.Env]] = {
    name: module.ENV for name, module in ENVIRONMENT_MODULES.items()
}


def make_env(system: str, **options: Any) -> gym.Env:
    """The environment of ``system`` (``options`` go to its constructor)."""
    if system not in ENVIRONMENTS:
        raise UnknownNameError("DRL environment", system, ENVIRONMENTS)
    return ENVIRONMENTS[system](**options)


__all__ = ["ENVIRONMENTS", "ENVIRONMENT_MODULES", "make_env"]
