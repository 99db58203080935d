"""A small auto-associative neural network (autoencoder) in numpy.

The paper's AANN-Comparison baseline needs, per skill, a network trained to
reproduce that skill's stage vectors; its reconstruction error on a new stage
says how familiar the stage is. This module is only the network: inputs ->
tanh bottleneck -> linear outputs, trained by full-batch Adam on the mean
squared reconstruction error, seeded and bounded in epochs so that training is
reproducible and its cost is known in advance. Pure: no I/O.

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> line = rng.normal(size=(200, 1)) * np.array([[1.0, 2.0, -1.0]])
>>> net = AutoEncoder.fit(line, hidden=1, epochs=400, seed=0)
>>> bool(net.reconstruction_error(line).mean() < 0.1)
True
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

FORMAT_VERSION = 1

#: A float array: the weights, the stage vectors and their errors.
FloatArray = npt.NDArray[np.float64]


class AutoEncoder:
    """inputs (d) -> tanh(W1 x + b1) (hidden) -> W2 z + b2 (d).

    Parameters
    ----------
    w1 : array (d, hidden)
    b1 : array (hidden,)
    w2 : array (hidden, d)
    b2 : array (d,)
    """

    def __init__(
        self, w1: npt.ArrayLike, b1: npt.ArrayLike, w2: npt.ArrayLike, b2: npt.ArrayLike
    ) -> None:
        self.w1 = np.asarray(w1, dtype=float)
        self.b1 = np.asarray(b1, dtype=float)
        self.w2 = np.asarray(w2, dtype=float)
        self.b2 = np.asarray(b2, dtype=float)
        d, h = self.w1.shape if self.w1.ndim == 2 else (None, None)
        if d is None or self.b1.shape != (h,) or self.w2.shape != (h, d) or self.b2.shape != (d,):
            raise ValueError(
                "autoencoder weights have inconsistent shapes: "
                f"w1 {self.w1.shape}, b1 {self.b1.shape}, w2 {self.w2.shape}, "
                f"b2 {self.b2.shape}"
            )
        for name, array in (("w1", self.w1), ("b1", self.b1), ("w2", self.w2), ("b2", self.b2)):
            if not np.all(np.isfinite(array)):
                raise ValueError(f"autoencoder weight {name} holds a non-finite number")

    @property
    def inputs(self) -> int:
        """Length d of the vectors the network reconstructs."""
        return int(self.w1.shape[0])

    @property
    def hidden(self) -> int:
        """Width of the tanh bottleneck."""
        return int(self.w1.shape[1])

    @classmethod
    def fit(
        cls,
        x: npt.ArrayLike,
        *,
        hidden: int = 8,
        epochs: int = 300,
        learning_rate: float = 0.01,
        seed: int = 0,
    ) -> AutoEncoder:
        """Train on the rows of ``x`` (n, d) by full-batch Adam.

        ``epochs`` full-batch steps exactly (no early stopping, so the cost is
        n * d * hidden * epochs multiply-adds and the result depends only on
        the data and the seed).
        """
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[0] == 0 or x.shape[1] == 0:
            raise ValueError(
                f"autoencoder training data must be a non-empty (n, d) array, got shape {x.shape}"
            )
        if not np.all(np.isfinite(x)):
            raise ValueError("autoencoder training data holds a non-finite number")
        if not (isinstance(hidden, int) and hidden >= 1):
            raise ValueError(f"hidden must be a positive integer, got {hidden!r}")
        if not (isinstance(epochs, int) and epochs >= 0):
            raise ValueError(f"epochs must be a non-negative integer, got {epochs!r}")
        if not (learning_rate > 0 and math.isfinite(learning_rate)):
            raise ValueError(f"learning_rate must be a positive number, got {learning_rate!r}")
        n, d = x.shape
        rng = np.random.default_rng(seed)
        # Glorot-style scale keeps tanh out of saturation at the start.
        params = [
            rng.normal(scale=1.0 / math.sqrt(d), size=(d, hidden)),
            np.zeros(hidden),
            rng.normal(scale=1.0 / math.sqrt(hidden), size=(hidden, d)),
            np.zeros(d),
        ]
        first = [np.zeros_like(p) for p in params]
        second = [np.zeros_like(p) for p in params]
        beta1, beta2, tiny = 0.9, 0.999, 1e-8
        for step in range(1, epochs + 1):
            w1, b1, w2, b2 = params
            z = np.tanh(x @ w1 + b1)
            residual = z @ w2 + b2 - x
            # Loss = mean over rows and columns of residual**2.
            grad_out = 2.0 * residual / (n * d)
            grad_w2 = z.T @ grad_out
            grad_b2 = grad_out.sum(axis=0)
            grad_z = (grad_out @ w2.T) * (1.0 - z * z)
            grad_w1 = x.T @ grad_z
            grad_b1 = grad_z.sum(axis=0)
            grads = [grad_w1, grad_b1, grad_w2, grad_b2]
            for i, g in enumerate(grads):
                first[i] = beta1 * first[i] + (1 - beta1) * g
                second[i] = beta2 * second[i] + (1 - beta2) * g * g
                m_hat = first[i] / (1 - beta1**step)
                v_hat = second[i] / (1 - beta2**step)
                params[i] = params[i] - learning_rate * m_hat / (np.sqrt(v_hat) + tiny)
        return cls(*params)

    def reconstruct(self, x: npt.ArrayLike) -> FloatArray:
        """The network's output for the rows of ``x`` (n, d) or one vector (d,)."""
        rows = np.asarray(x, dtype=np.float64)
        out: FloatArray = np.tanh(rows @ self.w1 + self.b1) @ self.w2 + self.b2
        return out

    def reconstruction_error(self, x: npt.ArrayLike) -> FloatArray:
        """Mean squared reconstruction error per row of ``x`` (n, d) -> (n,),
        in the squared units of ``x``; a scalar array for one vector (d,)."""
        rows = np.asarray(x, dtype=np.float64)
        if rows.shape[-1] != self.inputs:
            raise ValueError(
                f"the autoencoder takes vectors of length {self.inputs}, "
                f"got length {rows.shape[-1]}"
            )
        residual = self.reconstruct(rows) - rows
        error: FloatArray = np.mean(residual * residual, axis=-1)
        return error

    def to_dict(self) -> dict[str, Any]:
        """JSON-able state (nested lists of floats), versioned."""
        return {
            "version": FORMAT_VERSION,
            "w1": self.w1.tolist(),
            "b1": self.b1.tolist(),
            "w2": self.w2.tolist(),
            "b2": self.b2.tolist(),
        }

    @classmethod
    def from_dict(cls, state: dict[str, Any]) -> AutoEncoder:
        """Inverse of :meth:`to_dict`; ValueError naming what is wrong."""
        if not isinstance(state, dict):
            raise ValueError(f"autoencoder state must be a JSON object, got {type(state).__name__}")
        if state.get("version") != FORMAT_VERSION:
            raise ValueError(
                f"autoencoder state has version {state.get('version')!r}, "
                f"this program reads version {FORMAT_VERSION}"
            )
        missing = [k for k in ("w1", "b1", "w2", "b2") if k not in state]
        if missing:
            raise ValueError(f"autoencoder state lacks {', '.join(missing)}")
        try:
            arrays = [np.asarray(state[k], dtype=float) for k in ("w1", "b1", "w2", "b2")]
        except (TypeError, ValueError) as error:
            raise ValueError(f"autoencoder weights are not arrays of numbers ({error})") from error
        return cls(*arrays)
