"""Switching rules of the RQ3 hybrid controllers, as numba functions shared by the closed loops.

A hybrid runs two controllers, *A* and *B*, at every control sample and applies
``w a_A + (1 - w) a_B``, where the weight ``w`` of controller A comes from one of three rules
(the reference cards' §7; each system module says which controller is A and which signal
the scenario rule reads):

* **random** (``hr0.1``, ``hr1``): a draw ``g ~ N(0, 1)`` held for ``period`` seconds (the
  artifacts' ``Random Number`` block with that sample time); ``w = 1`` (A acts) when
  ``g > 0``, else ``w = 0``. A symmetric draw is a fair coin, so a rule written on another
  symmetric block (AFC's ``Uniform Random Number`` in [-1, 1]) has the same law;
* **average** (``ha``): ``w = 1/2``;
* **scenario** (``hs``): ``w = 1`` when a signal exceeds a threshold (``>``, or ``>=`` when
  ``inclusive``), else ``w = 0``. A rule that gives A the *small* values of a signal ``s``
  passes ``-s`` and ``-threshold`` (strict ``>``: ``s < threshold``).

The rule travels as a :class:`SwitchRule` named tuple (numba specialises on its types, so one
compiled loop takes every rule).

Reproducible randomness. MATLAB's stream cannot be copied, so the draws come from a
*counter-based* generator: the ``j``-th draw of a simulation is a pure function of that
simulation's 64-bit seed and ``j`` (SplitMix64 on ``mix(seed) + (j + 1) gamma``, then
Box-Muller), with no state to carry or share between the threads of a ``prange`` loop. The
draw of grid sample ``k`` is draw ``k // hold`` (``hold = period / dt`` samples), so the
switch changes only at multiples of the period. :func:`simulation_seeds` gives each
simulation of a batch its seed: either the run's ``switch_seed`` itself (the same switching
sequence in every simulation: the ACC, CSTR and AFC artifacts' fixed seed 0), or a hash of
``switch_seed`` and the simulation's input array (a fresh sequence per simulation, as WTK's
``InitFcn`` redraws the seed, while ``System.simulate(u)`` stays a deterministic function of
``u``, whatever else is in the batch).
"""

from __future__ import annotations

import hashlib
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

#: Rule codes of :class:`SwitchRule`.
SCENARIO, RANDOM, AVERAGE = 0, 1, 2
#: The registered hybrid variants (the id suffix): ``(rule code, random hold period in s)``.
HYBRID_VARIANTS: dict[str, tuple[int, float]] = {
    "hs": (SCENARIO, 0.0),
    "hr0.1": (RANDOM, 0.1),
    "hr1": (RANDOM, 1.0),
    "ha": (AVERAGE, 0.0),
}

_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


class SwitchRule(NamedTuple):
    """One hybrid's rule: ``mode`` (:data:`SCENARIO`, :data:`RANDOM` or :data:`AVERAGE`),
    ``hold`` (grid samples a random draw is held), ``threshold`` and ``inclusive`` (the
    scenario test ``signal > threshold``, or ``>=`` when ``inclusive``)."""

    mode: int
    hold: int
    threshold: float
    inclusive: bool


def switch_rule(variant: str, dt: float, threshold: float, inclusive: bool) -> SwitchRule:
    """The :class:`SwitchRule` of ``variant`` (a key of :data:`HYBRID_VARIANTS`) on a grid of
    ``dt`` s; ``threshold`` and ``inclusive`` serve the scenario rule.

    Raises ``ValueError`` for an unknown variant or a random period that is not a multiple
    of ``dt``.
    """
    if variant not in HYBRID_VARIANTS:
        raise ValueError(f"unknown hybrid variant {variant!r}; choose from {list(HYBRID_VARIANTS)}")
    mode, period = HYBRID_VARIANTS[variant]
    hold = 1
    if mode == RANDOM:
        hold = round(period / dt)
        if hold < 1 or abs(hold * dt - period) > 1e-9 * period:
            raise ValueError(f"the switch period {period} s is not a multiple of dt = {dt} s")
    return SwitchRule(int(mode), int(hold), float(threshold), bool(inclusive))


def rule_description(
    variant: str, scenario: str, average: str, random_pair: str, draw: str = "an N(0,1) draw"
) -> str:
    """How the hybrid ``variant`` picks its command, in words, for an entry's description:
    ``scenario`` (``-hs``), ``average`` (``-ha``), or, for a random rule, ``random_pair``
    ("the MPC or DDPG"; may be empty) chosen by the sign of ``draw`` held the rule's period."""
    mode, period = HYBRID_VARIANTS[variant]
    if mode == SCENARIO:
        return scenario
    if mode == AVERAGE:
        return average
    return f"{random_pair} by the sign of {draw} held {period:g} s".lstrip()


def check_switch_seed(seed: object, benchmark: str) -> None:
    """Raise ``ValueError`` unless ``seed`` is an int in ``[0, 2**64)`` (a ``switch_seed``)."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= seed < 2**64:
        raise ValueError(f"{benchmark}: switch_seed must be an int in [0, 2**64), got {seed!r}")


def simulation_seeds(u: NDArray[np.float64], seed: int, per_simulation: bool) -> NDArray[np.uint64]:
    """The switch seed of every simulation of the batch ``u`` ``(B, n, m)``, shape ``(B,)``.

    Without ``per_simulation`` every simulation gets ``seed``; with it, simulation ``b`` gets
    the first 8 bytes (little-endian) of the BLAKE2b hash of ``u[b]``'s float64 bytes keyed by
    ``seed``: deterministic across runs, processes and batch compositions.
    """
    batch = u.shape[0]
    if not per_simulation:
        return np.full(batch, seed, dtype=np.uint64)
    key = int(seed).to_bytes(8, "little")
    rows = np.ascontiguousarray(u, dtype="<f8")
    seeds = np.empty(batch, dtype=np.uint64)
    for b in range(batch):
        digest = hashlib.blake2b(rows[b].tobytes(), digest_size=8, key=key).digest()
        seeds[b] = int.from_bytes(digest, "little")
    return seeds


@njit(cache=True)
def _mix(z):
    """SplitMix64's finaliser of the uint64 ``z``."""
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def counter_uniform(seed, counter):
    """The ``counter``-th uniform draw in ``[0, 1)`` (53 bits) of the stream ``seed`` (uint64):
    SplitMix64 at position ``counter``, a pure function of both."""
    z = _mix(_mix(np.uint64(seed)) + (np.uint64(counter) + np.uint64(1)) * _GAMMA)
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def counter_normal(seed, counter):
    """The ``counter``-th ``N(0, 1)`` draw of the stream ``seed``: Box-Muller on the uniform
    draws ``2 counter`` and ``2 counter + 1``."""
    u1 = 1.0 - counter_uniform(seed, 2 * counter)  # in (0, 1]
    u2 = counter_uniform(seed, 2 * counter + 1)
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)


@njit(cache=True)
def random_gate(seed, k, hold):
    """The random rule at grid sample ``k``: ``True`` (controller A) when the draw held over
    samples ``[j hold, (j + 1) hold)``, ``j = k // hold``, is positive."""
    return counter_normal(seed, k // hold) > 0.0


@njit(cache=True)
def scenario_gate(signal, threshold, inclusive):
    """The scenario rule: ``True`` (controller A) when ``signal > threshold`` (``>=`` when
    ``inclusive``); a NaN signal gives ``False``."""
    return signal >= threshold if inclusive else signal > threshold


@njit(cache=True)
def switch_weight(rule, seed, k, signal):
    """The weight of controller A at grid sample ``k`` under ``rule`` (a :class:`SwitchRule`):
    ``1`` or ``0`` (random, scenario: ``signal`` is the scenario rule's signal, unused by the
    other rules) or ``0.5`` (average); ``seed`` (uint64) is the simulation's switch seed."""
    if rule.mode == AVERAGE:
        return 0.5
    if rule.mode == RANDOM:
        gate = random_gate(seed, k, rule.hold)
    else:
        gate = scenario_gate(signal, rule.threshold, rule.inclusive)
    return 1.0 if gate else 0.0


@njit(cache=True)
def blend(w, a, b):
    """``w a + (1 - w) b``, exactly ``a`` at ``w = 1`` and exactly ``b`` at ``w = 0`` (even
    when the other action is not finite)."""
    if w == 1.0:
        return a
    if w == 0.0:
        return b
    return w * a + (1.0 - w) * b
