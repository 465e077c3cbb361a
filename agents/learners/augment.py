"""Per-episode colour augmentation of the training frames: the recipe key ``augment``.

Why: RoomSeen trains on three wall textures and is evaluated on RoomUnseen's three others. At 150k steps the
default's Only Dense runs reach the training success of its Only Sparse runs (0.61 against 0.59 on RoomSeen, the
mean of ten seeds each) but keep less of it on the unseen walls (0.51 against 0.59; results/tuning-maze/README.md,
"What Only Dense loses on the unseen walls"): a policy whose features lean on the training walls' colours. Colour
jitter (RAD, Laskin et al. 2020; DrAC, Raileanu et al. 2021) is the standard agent-side remedy: the learner never
sees one wall colour twice in a row, so a feature keyed to it stops paying.

Each episode of each env draws its own jitter, used for every frame of that episode (so the recurrent state sees
one consistent lighting, not flicker): per colour channel a gain in ``[1 - channel_gain, 1 + channel_gain]``, and
one brightness offset in ``[-brightness, brightness]`` (a fraction of 255) for all three, applied with probability
``p`` (the other episodes stay clean, as random-network augmentation mixes in clean frames). Only the first three
channels of an ``H x W x C`` uint8 frame change: the depth channel of RGB-D frames carries geometry, which no
wall texture alters. Only the training envs are wrapped; evaluations and probes see the env's own frames.

The wrapper sits above RND (whose novelty bonus is computed on clean frames) and under VecNormalize. A finished
episode's ``terminal_observation`` gets that episode's jitter, so the value that bootstraps a truncation sees the
frame the policy saw.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from tolman.agents.learners.frames import image_space
from tolman.validation import is_finite_number

__all__ = ["Augment", "ColourJitter"]

#: Channels the jitter changes: red, green and blue (a fourth, depth, is left alone).
COLOUR_CHANNELS = 3


@dataclass(frozen=True)
class Augment:
    """The jitter's ranges: ``channel_gain`` and ``brightness`` in ``[0, 1)``, ``p`` in ``(0, 1]``."""

    channel_gain: float = 0.0
    brightness: float = 0.0
    p: float = 1.0

    @classmethod
    def parse(cls, value: Any, where: str = "augment") -> Augment:
        """From a recipe mapping with any of ``channel_gain``, ``brightness`` and ``p``.

        :raises ValueError: naming ``where`` and the key: an unknown key, a value out of range, or a jitter that
            changes nothing (both ranges 0).
        """
        if isinstance(value, Augment):
            return value
        keys = ("channel_gain", "brightness", "p")
        if not isinstance(value, Mapping) or not value or set(value) - set(keys):
            raise ValueError(f"{where} must be a mapping with keys from {', '.join(keys)}, e.g. "
                             f"{{channel_gain: 0.3, brightness: 0.1}}, got {value!r}")
        fields = {}
        for key in keys:
            if key not in value:
                continue
            number = value[key]
            ok = is_finite_number(number) and (0 < number <= 1 if key == "p" else 0 <= number < 1)
            if not ok:
                bounds = "in (0, 1], the share of episodes jittered" if key == "p" else "in [0, 1)"
                raise ValueError(f"{where}.{key} must be a number {bounds}, got {number!r}")
            fields[key] = float(number)
        augment = cls(**fields)
        if augment.channel_gain == 0.0 and augment.brightness == 0.0:
            raise ValueError(f"{where}: channel_gain and brightness are both 0, so the jitter changes nothing")
        return augment

    def to_dict(self) -> dict[str, float]:
        return {"channel_gain": self.channel_gain, "brightness": self.brightness, "p": self.p}


class ColourJitter(VecEnvWrapper):
    """Jitter the colours of every training frame, one draw per episode and env (see the module docstring).

    :param venv: the training VecEnv.
    :param augment: the ranges.
    :param seed: the run's seed.
    :param start: the step this session starts at, mixed into the seed so that a resumed run does not replay the
        draws of its first session.
    """

    def __init__(self, venv: VecEnv, augment: Augment, *, seed: int, start: int = 0) -> None:
        super().__init__(venv)
        self.augment = augment
        frame, self._key = image_space(venv.observation_space, who="augment")
        if len(frame.shape) != 3 or frame.dtype != np.uint8:
            raise ValueError(f"augment needs an H x W x C uint8 frame in the observation, got {venv.observation_space}")
        self._channels = min(COLOUR_CHANNELS, int(frame.shape[-1]))
        self._rng = np.random.default_rng([int(seed), int(start), 0xC010])
        self._gain = np.ones((self.num_envs, self._channels), dtype=np.float32)
        self._offset = np.zeros(self.num_envs, dtype=np.float32)

    def _draw(self, env: int) -> None:
        """New jitter for ``env``'s next episode (identity with probability ``1 - p``)."""
        a = self.augment
        gain = self._rng.uniform(1.0 - a.channel_gain, 1.0 + a.channel_gain, self._channels)
        offset = self._rng.uniform(-a.brightness, a.brightness) * 255.0
        if self._rng.random() >= a.p:
            gain, offset = np.ones(self._channels), 0.0
        self._gain[env], self._offset[env] = gain, offset

    def _jitter(self, frames: np.ndarray, gain: np.ndarray, offset: np.ndarray) -> np.ndarray:
        """``frames`` (``... x H x W x C``) with their colour channels scaled and shifted; ``gain`` broadcasts
        against ``... x C``."""
        out = frames.copy()
        colour = frames[..., : self._channels].astype(np.float32)
        colour = colour * gain[..., None, None, :] + offset[..., None, None, None]
        out[..., : self._channels] = np.clip(np.rint(colour), 0, 255).astype(np.uint8)
        return out

    def _apply(self, obs: Any, envs: slice | int = slice(None)) -> Any:
        gain, offset = self._gain[envs], np.asarray(self._offset[envs])
        if self._key is None:
            return self._jitter(obs, gain, offset)
        out = dict(obs)
        out[self._key] = self._jitter(obs[self._key], gain, offset)
        return out

    def reset(self) -> Any:
        obs = self.venv.reset()
        for env in range(self.num_envs):
            self._draw(env)
        return self._apply(obs)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        for env in np.flatnonzero(dones):
            terminal = infos[env].get("terminal_observation")
            if terminal is not None:
                infos[env]["terminal_observation"] = self._apply(terminal, int(env))
            self._draw(int(env))
        return self._apply(obs), rewards, dones, infos
