"""AANN-Comparison, the paper's baseline: one autoencoder per skill, its
reconstruction error on each stage as similarity, over a window of nu events."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from psl.aann import AutoEncoder
from psl.recognizers.base import (
    Event,
    RecognizerError,
    Ring,
    Skill,
    _check_demos,
    _check_nu,
    _field,
    _Windowed,
)


class AANNComparison(_Windowed):
    """AANN-Comparison, the paper's baseline: one autoencoder per skill.

    Stages (u_k, y_k) become vectors through ``featurize(action_event,
    observation_event) -> 1-D array`` supplied by the caller (the robot side
    knows what events mean; psl does not). Vectors are standardized with the
    mean and standard deviation over every skill's training stages (shared,
    so that the skills' errors are on one scale). Per skill beta, an
    :class:`psl.aann.AutoEncoder` is trained on beta's stages; its mean
    squared reconstruction error err on a stage becomes the similarity
    exp(-err / scale_beta), scale_beta the mean reconstruction error over
    beta's own training stages (at least ``min_scale``), so a stage as
    familiar as beta's average training stage scores exp(-1).

    Events in: an observation closes a stage with the action before it (the
    last action since reset); an observation with no action before it closes
    no stage. Which events are actions is told by ``is_action(event)``, or,
    when that is None, by alternation: action, observation, action, ... from
    each reset (the demonstration format eta = (u_1, y_1, u_2, y_2, ...)).

    raw lambda_beta = mean similarity over the stages whose observation lies
    among the last nu events (0 when there is none yet).

    ``to_dict`` saves the networks and the standardization but not the
    featurizer (code is never saved): pass ``featurize`` (and ``is_action``)
    again to ``from_dict``.
    """

    kind = "aann"

    def __init__(
        self,
        networks: Mapping[Skill, AutoEncoder],
        scales: Mapping[Skill, float],
        mean: npt.ArrayLike,
        std: npt.ArrayLike,
        *,
        nu: int,
        featurize: Callable[[Event, Event], Any],
        is_action: Callable[[Event], bool] | None = None,
    ):
        super().__init__(networks)
        self.nu = _check_nu(nu)
        if not callable(featurize):
            raise RecognizerError("AANN-Comparison needs a featurize(action, observation) callable")
        self._networks = {skill: networks[skill] for skill in self._skills}
        self._scales = {}
        for skill in self._skills:
            scale = scales[skill]
            if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0):
                raise RecognizerError(
                    f"the error scale of skill {skill!r} must be a positive number, got {scale!r}"
                )
            self._scales[skill] = float(scale)
        self._mean = np.asarray(mean, dtype=float)
        self._std = np.asarray(std, dtype=float)
        width = self._mean.shape
        if (
            self._mean.ndim != 1
            or self._std.shape != width
            or np.any(self._std <= 0)
            or not np.all(np.isfinite(self._mean))
            or not np.all(np.isfinite(self._std))
        ):
            raise RecognizerError(
                "AANN standardization must be two equal-length vectors of "
                "finite numbers, with positive deviations"
            )
        for skill, network in self._networks.items():
            if network.inputs != width[0]:
                raise RecognizerError(
                    f"the network of skill {skill!r} takes {network.inputs} "
                    f"inputs, the stage vectors have {width[0]}"
                )
        self._featurize = featurize
        self._is_action = is_action
        self._scale_vector = np.array([self._scales[s] for s in self._skills])
        # All skills' networks stacked, so a stage costs one batched pass
        # instead of one small numpy call per skill (when widths agree).
        nets = [self._networks[skill] for skill in self._skills]
        self._stacked: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None
        if len({net.hidden for net in nets}) == 1:
            self._stacked = (
                np.stack([n.w1 for n in nets]),
                np.stack([n.b1 for n in nets]),
                np.stack([n.w2 for n in nets]),
                np.stack([n.b2 for n in nets]),
            )
        else:
            self._stacked = None
        self.reset()

    @classmethod
    def train(
        cls,
        demos: Mapping[Skill, Iterable[Sequence[Event]]],
        *,
        nu: int,
        featurize: Callable[[Event, Event], Any],
        is_action: Callable[[Event], bool] | None = None,
        hidden: int = 8,
        epochs: int = 300,
        learning_rate: float = 0.01,
        seed: int = 0,
        min_scale: float = 1e-3,
    ) -> AANNComparison:
        """Train one autoencoder per skill on the stage vectors of its
        demonstrations (``hidden`` tanh units, ``epochs`` full-batch Adam
        steps at ``learning_rate``, seeded by ``seed``)."""
        _check_nu(nu)
        demos = _check_demos(demos)
        if not callable(featurize):
            raise RecognizerError("AANN-Comparison needs a featurize(action, observation) callable")
        if not (min_scale > 0 and math.isfinite(min_scale)):
            raise RecognizerError(f"min_scale must be a positive number, got {min_scale!r}")
        vectors = {
            skill: stage_vectors(sequences, featurize, is_action)
            for skill, sequences in demos.items()
        }
        for skill, x in vectors.items():
            if len(x) == 0:
                raise RecognizerError(
                    f"the demonstrations of skill {skill!r} hold no stage "
                    "(an action followed by an observation)"
                )
        widths = {x.shape[1] for x in vectors.values()}
        if len(widths) != 1:
            raise RecognizerError(
                f"featurize returned vectors of different lengths {sorted(widths)}"
            )
        everything = np.concatenate(list(vectors.values()))
        mean = everything.mean(axis=0)
        std = everything.std(axis=0)
        std[std == 0] = 1.0  # a constant feature carries no information; keep it harmless
        networks, scales = {}, {}
        for offset, (skill, x) in enumerate(vectors.items()):
            z = (x - mean) / std
            try:
                network = AutoEncoder.fit(
                    z, hidden=hidden, epochs=epochs, learning_rate=learning_rate, seed=seed + offset
                )
            except ValueError as error:
                raise RecognizerError(
                    f"cannot train the network of skill {skill!r}: {error}"
                ) from error
            networks[skill] = network
            scales[skill] = max(float(network.reconstruction_error(z).mean()), min_scale)
        return cls(networks, scales, mean, std, nu=nu, featurize=featurize, is_action=is_action)

    def _arguments(self) -> tuple[tuple[Any, ...], dict[str, Any]]:
        return (
            (self._networks, self._scales, self._mean, self._std),
            {"featurize": self._featurize, "is_action": self._is_action},
        )

    def reset(self) -> None:
        self._last_action: Event | None = None
        self._events_since_reset = 0
        self._ring = Ring(self.nu)
        self._stages = 0
        self._sum = np.zeros(len(self._skills))
        self._pushes = 0

    def _event_is_action(self, event: Event) -> bool:
        if self._is_action is not None:
            return bool(self._is_action(event))
        return self._events_since_reset % 2 == 0

    def similarities(self, action: Event, observation: Event) -> np.ndarray:
        """exp(-err_beta / scale_beta) of one stage, in the order of skills."""
        x = np.asarray(self._featurize(action, observation), dtype=float)
        if x.shape != self._mean.shape:
            raise RecognizerError(
                f"featurize returned a vector of shape {x.shape} for "
                f"({action!r}, {observation!r}); the networks take "
                f"{self._mean.shape}"
            )
        if not np.all(np.isfinite(x)):
            raise RecognizerError(
                f"featurize returned a non-finite number for ({action!r}, {observation!r})"
            )
        z = (x - self._mean) / self._std
        if self._stacked is not None:
            w1, b1, w2, b2 = self._stacked
            hidden = np.tanh(np.einsum("d,kdh->kh", z, w1) + b1)
            residual = np.einsum("kh,khd->kd", hidden, w2) + b2 - z
            errors = np.mean(residual * residual, axis=1)
        else:
            errors = np.array(
                [self._networks[skill].reconstruction_error(z) for skill in self._skills]
            )
        similarities: np.ndarray = np.exp(-errors / self._scale_vector)
        return similarities

    def update_one(self, event: Event) -> None:
        self._absorb(self._closing(event))

    def _closing(self, event: Event) -> np.ndarray | None:
        """The similarities of the stage ``event`` closes (None: it closes
        none), the last action and the event count updated."""
        entering = None
        if self._event_is_action(event):
            self._last_action = event
        elif self._last_action is not None:
            entering = self.similarities(self._last_action, event)
        self._events_since_reset += 1
        return entering

    def evidence(self, sequence: Iterable[Event]) -> list[np.ndarray | None]:
        """The similarities of the stage each event of ``sequence`` closes
        (None where it closes none): they do not depend on nu. Resets the
        recognizer."""
        self.reset()
        closing = [self._closing(event) for event in sequence]
        self.reset()
        return closing

    def trace_evidence(
        self, evidence: Sequence[np.ndarray | None], read: Sequence[bool] | None = None
    ) -> np.ndarray:
        """:meth:`trace` from :meth:`evidence`, bit for bit: the same window
        steps, without the networks."""
        return self._replay(evidence, read, self._absorb)

    def _absorb(self, entering: np.ndarray | None) -> None:
        """The window step: the stage's similarities enter (None: no stage)."""
        # An event that closes no stage enters as False (None: an empty slot).
        leaving = self._ring.push(False if entering is None else entering)
        if leaving is not None and leaving is not False:
            self._sum -= leaving
            self._stages -= 1
        if entering is not None:
            self._sum += entering
            self._stages += 1
        self._pushes += 1
        if self._pushes % self.nu == 0:
            # Re-add from the ring once per window so float drift stays bounded.
            present = [v for v in self._ring.values() if v is not None and v is not False]
            self._sum = np.sum(present, axis=0) if present else np.zeros(len(self._skills))

    def raw_lambdas(self) -> dict[Skill, float]:
        if self._stages == 0:
            return {skill: 0.0 for skill in self._skills}
        means = np.clip(self._sum / self._stages, 0.0, 1.0)
        return {skill: float(value) for skill, value in zip(self._skills, means)}

    def _state(self) -> dict[str, Any]:
        return {
            "nu": self.nu,
            "mean": self._mean.tolist(),
            "std": self._std.tolist(),
            "scales": [self._scales[skill] for skill in self._skills],
            "networks": [self._networks[skill].to_dict() for skill in self._skills],
        }

    @classmethod
    def from_dict(
        cls,
        state: Mapping[str, Any],
        *,
        featurize: Callable[[Event, Event], Any],
        is_action: Callable[[Event], bool] | None = None,
    ) -> AANNComparison:
        skills = cls._check_header(state)
        nu = _field(state, "nu", int, "aann state")
        scales = _field(state, "scales", list, "aann state")
        states = _field(state, "networks", list, "aann state")
        if len(scales) != len(skills) or len(states) != len(skills):
            raise RecognizerError("aann state must hold a network and a scale for every skill")
        networks = {}
        for skill, network_state in zip(skills, states):
            try:
                networks[skill] = AutoEncoder.from_dict(network_state)
            except ValueError as error:
                raise RecognizerError(f"aann network of skill {skill!r}: {error}") from error
        try:
            mean = np.asarray(_field(state, "mean", list, "aann state"), dtype=float)
            std = np.asarray(_field(state, "std", list, "aann state"), dtype=float)
        except (TypeError, ValueError) as error:
            raise RecognizerError(f"aann standardization is not numbers ({error})") from error
        return cls(
            networks,
            dict(zip(skills, scales)),
            mean,
            std,
            nu=nu,
            featurize=featurize,
            is_action=is_action,
        )


def stage_vectors(
    sequences: Iterable[Sequence[Event]],
    featurize: Callable[[Event, Event], Any],
    is_action: Callable[[Event], bool] | None = None,
) -> np.ndarray:
    """The stage vectors featurize(u_k, y_k) of ``sequences``, by the same
    pairing rule as AANNComparison.update_one; an array (stages, d)."""
    rows = []
    for sequence in sequences:
        last_action = None
        for position, event in enumerate(sequence):
            action = bool(is_action(event)) if is_action is not None else position % 2 == 0
            if action:
                last_action = event
            elif last_action is not None:
                rows.append(np.asarray(featurize(last_action, event), dtype=float))
    if not rows:
        return np.zeros((0, 0))
    shapes = {row.shape for row in rows}
    if len(shapes) != 1 or len(next(iter(shapes))) != 1:
        raise RecognizerError(
            f"featurize must return 1-D vectors of one length, got shapes {sorted(shapes)}"
        )
    x = np.stack(rows)
    if not np.all(np.isfinite(x)):
        raise RecognizerError("featurize returned a non-finite number for a training stage")
    return x
