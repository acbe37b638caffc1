"""A deterministic neural-network policy (a multilayer perceptron) as a numba kernel.

A trained DRL agent ships as its *deterministic* policy: the actor's layers, the observation
normalisation in front of them and the action post-processing behind them (see
:mod:`stlfalsify.rl.export`, which writes the arrays from a Stable-Baselines3 model). The
closed loops call :func:`mlp_act` at every agent sample, inside their compiled kernels, so
running a DRL benchmark needs numpy and numba only.

Computation, for an observation ``o`` (``n_obs``,)::

    x_0 = clip((o - obs_mean) * obs_inv_std, -obs_clip, obs_clip)
    x_l = act_l(W_l x_{l-1} + b_l),   l = 1 .. L          (act: linear, ReLU or tanh)
    a   = post(x_L)

``post`` is one of

* :data:`POST_NONE`: ``a = x_L``;
* :data:`POST_UNSCALE`: ``a = low + (x_L + 1) (high - low) / 2`` (SB3's ``unscale_action``
  after a tanh-squashed actor: DDPG, TD3, SAC);
* :data:`POST_CLIP`: ``a = clip(x_L, low, high)`` (SB3's Gaussian policies, PPO and A2C,
  whose deterministic action is the mean, clipped to the action box);
* :data:`POST_ARGMAX`: ``a = table[argmax x_L]`` (a discrete action space; row ``i`` of
  ``table`` is the physical action of index ``i``).

The arrays travel as one :class:`MLP` named tuple, so a compiled loop takes any network
without recompiling (numba specialises on the types, not the sizes).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

#: Activation codes, per layer.
LINEAR, RELU, TANH = 0, 1, 2
#: Action post-processing codes (see the module docstring).
POST_NONE, POST_UNSCALE, POST_CLIP, POST_ARGMAX = 0, 1, 2, 3

F64 = NDArray[np.float64]


class MLP(NamedTuple):
    """A deterministic policy's arrays (float64 unless noted).

    ``weights``: every layer's ``W_l`` (``dims[l] x dims[l-1]``, row-major) concatenated;
    ``biases``: every ``b_l`` concatenated; ``dims`` (int64, ``L + 1``): input size, then each
    layer's output size; ``activations`` (int64, ``L``): per layer code; ``obs_mean``,
    ``obs_inv_std`` (``n_obs``,) and ``obs_clip`` (scalar, ``inf`` for none); ``post`` (int):
    the post-processing code; ``low``, ``high`` (``n_act``,): the action box; ``table``
    (``k x n_act``): the actions of a discrete policy (``0 x n_act`` otherwise).
    """

    weights: F64
    biases: F64
    dims: NDArray[np.int64]
    activations: NDArray[np.int64]
    obs_mean: F64
    obs_inv_std: F64
    obs_clip: float
    post: int
    low: F64
    high: F64
    table: F64

    @property
    def n_obs(self) -> int:
        """Length of the observation vector."""
        return int(self.dims[0])

    @property
    def n_act(self) -> int:
        """Length of the action vector."""
        return int(self.low.size)

    @property
    def n_workspace(self) -> int:
        """Length of the scratch buffer :func:`mlp_act` needs (twice the widest layer)."""
        return 2 * int(self.dims.max())


def make_mlp(
    layers: list[tuple[F64, F64]],
    activations: list[int],
    *,
    low: F64,
    high: F64,
    post: int,
    obs_mean: F64 | None = None,
    obs_inv_std: F64 | None = None,
    obs_clip: float = np.inf,
    table: F64 | None = None,
) -> MLP:
    """An :class:`MLP` from per-layer ``(W, b)`` pairs (``W``: ``out x in``) and checks.

    Raises ``ValueError`` when the shapes do not chain, an activation or post code is
    unknown, or the action box and the network's output do not agree.
    """
    if not layers or len(layers) != len(activations):
        raise ValueError("need one activation per layer and at least one layer")
    dims = [int(np.shape(layers[0][0])[1])]
    for i, (w, b) in enumerate(layers):
        w, b = np.asarray(w), np.asarray(b)
        if w.ndim != 2 or w.shape[1] != dims[-1] or b.shape != (w.shape[0],):
            raise ValueError(f"layer {i}: W {w.shape} and b {b.shape} do not chain to {dims[-1]}")
        dims.append(w.shape[0])
    if any(a not in (LINEAR, RELU, TANH) for a in activations):
        raise ValueError(f"unknown activation code in {activations}")
    if post not in (POST_NONE, POST_UNSCALE, POST_CLIP, POST_ARGMAX):
        raise ValueError(f"unknown post-processing code {post}")
    low = np.atleast_1d(np.asarray(low, dtype=np.float64))
    high = np.atleast_1d(np.asarray(high, dtype=np.float64))
    n_act = low.size
    table = np.zeros((0, n_act)) if table is None else np.asarray(table, dtype=np.float64)
    if post == POST_ARGMAX:
        if table.shape != (dims[-1], n_act):
            raise ValueError(f"table must be {(dims[-1], n_act)}, got {table.shape}")
    elif dims[-1] != n_act or high.shape != low.shape:
        raise ValueError(f"the network outputs {dims[-1]} values for an action of {n_act}")
    n_obs = dims[0]
    mean = np.zeros(n_obs) if obs_mean is None else np.asarray(obs_mean, dtype=np.float64)
    inv = np.ones(n_obs) if obs_inv_std is None else np.asarray(obs_inv_std, dtype=np.float64)
    if mean.shape != (n_obs,) or inv.shape != (n_obs,):
        raise ValueError(f"observation normalisation must have shape ({n_obs},)")
    return MLP(
        weights=np.concatenate([np.asarray(w, dtype=np.float64).ravel() for w, _ in layers]),
        biases=np.concatenate([np.asarray(b, dtype=np.float64).ravel() for _, b in layers]),
        dims=np.asarray(dims, dtype=np.int64),
        activations=np.asarray(activations, dtype=np.int64),
        obs_mean=mean,
        obs_inv_std=inv,
        obs_clip=float(obs_clip),
        post=int(post),
        low=low,
        high=high,
        table=table,
    )


@njit(cache=True, fastmath={"reassoc", "contract"})
def _dot(a: F64, b: F64) -> float:
    """``a . b``, vectorised (reassociated sums: differs from a sequential sum by rounding,
    about 1e-16 relative)."""
    s = 0.0
    for i in range(a.size):
        s += a[i] * b[i]
    return s


@njit(cache=True)
def mlp_act(net: MLP, obs: F64, work: F64, action: F64) -> None:
    """Write the policy's action for ``obs`` (``n_obs``,) into ``action`` (``n_act``,).

    ``work`` is a scratch buffer of at least ``net.n_workspace`` floats (allocated once per
    simulation by the caller, so the kernel allocates nothing per step).
    """
    dims = net.dims
    width = work.size // 2
    cur = 0  # the current layer's values live in work[cur * width : ...]
    clip = net.obs_clip
    for i in range(dims[0]):
        x = (obs[i] - net.obs_mean[i]) * net.obs_inv_std[i]
        work[i] = min(max(x, -clip), clip)
    w_at = 0
    b_at = 0
    for layer in range(dims.size - 1):
        n_in = dims[layer]
        n_out = dims[layer + 1]
        src = cur * width
        dst = (1 - cur) * width
        code = net.activations[layer]
        x = work[src : src + n_in]
        for j in range(n_out):
            row = w_at + j * n_in
            s = net.biases[b_at + j] + _dot(net.weights[row : row + n_in], x)
            if code == RELU:
                s = max(s, 0.0)
            elif code == TANH:
                s = np.tanh(s)
            work[dst + j] = s
        w_at += n_in * n_out
        b_at += n_out
        cur = 1 - cur
    out = cur * width
    n_act = action.size
    if net.post == POST_ARGMAX:
        best = 0
        for j in range(1, dims[dims.size - 1]):
            if work[out + j] > work[out + best]:
                best = j
        for i in range(n_act):
            action[i] = net.table[best, i]
        return
    for i in range(n_act):
        a = work[out + i]
        if net.post == POST_UNSCALE:
            a = net.low[i] + 0.5 * (a + 1.0) * (net.high[i] - net.low[i])
        elif net.post == POST_CLIP:
            a = min(max(a, net.low[i]), net.high[i])
        action[i] = a


def mlp_act_batch(net: MLP, obs: F64) -> F64:
    """Actions ``(N, n_act)`` for observations ``(N, n_obs)`` (a convenience for tests and
    reports; the closed loops call :func:`mlp_act` inside their kernels)."""
    obs = np.atleast_2d(np.asarray(obs, dtype=np.float64))
    if obs.shape[1] != net.n_obs:
        raise ValueError(f"observations must have {net.n_obs} columns, got {obs.shape[1]}")
    return _act_rows(net, obs)


@njit(cache=True)
def _act_rows(net: MLP, obs: F64) -> F64:
    out = np.empty((obs.shape[0], net.low.size))
    work = np.empty(2 * net.dims.max())
    for r in range(obs.shape[0]):
        mlp_act(net, obs[r], work, out[r])
    return out
