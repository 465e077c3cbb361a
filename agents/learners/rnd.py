"""Random Network Distillation (Burda et al. 2018), the intrinsic-motivation baseline (schedule ``rnd``; the paper
uses RND on continuous control and NGU, which tolman does not have, on ViZDoom).

A fixed, randomly initialised *target* network embeds each observation; a *predictor* network is trained to
match it. The prediction error is high on rarely seen observations, so it serves as a novelty bonus. As in
the RND paper:

* observations are whitened with running per-pixel mean/std and clipped to [-5, 5] before both networks
  (otherwise the random target's output barely depends on the input);
* the bonus is divided by a running std of the *intrinsic return*, a non-episodic discounted sum of bonuses
  (Burda et al., section 2.4), so its scale stays stable as the predictor improves;
* the predictor trains on a random ``update_proportion`` of each rollout's observations.

The bonus times ``coef`` (from the recipe) is added to the env reward on the learner side, in a VecEnv wrapper
*above* the per-env Monitors, so logged returns stay the unshaped task reward. We keep one value head (the bonus
is simply added to the sparse reward) rather than Burda's two heads, which RecurrentPPO does not have.

One head makes the intrinsic return episodic: ending an episode forfeits the bonus of every later step, so a
positive bonus pays the agent to avoid ending episodes. Burda et al. use a non-episodic intrinsic value for exactly
that reason. On RoomSeen, where touching either object ends the episode, it collapses the policy to spinning in
place (held-out success 0-0.075 at coef 0.5 and 5, 2 seeds each; docs/training.md, "RND on the rooms").
``terminal_bootstrap`` restores the non-episodic reading at terminations: the terminating step also gets
``coef * gamma * E[intrinsic return]``, the running mean of the normalised non-episodic intrinsic return, i.e.
what the episode's continuation would have been worth on average. Truncations need nothing: the learner already
bootstraps them with its value.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn
from torch import nn

from tolman.agents.learners.frames import image_space

__all__ = ["RNDCallback", "RNDRewardWrapper"]


def _embedding_net(shape: tuple[int, ...], features_dim: int) -> nn.Module:
    """A small conv net on HWC frames (channel-last as the VecEnv returns them), or an MLP for vectors."""
    if len(shape) == 3:
        h, w, c = shape
        convs = [(32, 8, 4), (64, 4, 2)] if min(h, w) >= 36 else [(32, 3, 1)]
        layers: list[nn.Module] = []
        channels = c
        for out, kernel, stride in convs:
            layers += [nn.Conv2d(channels, out, kernel, stride), nn.LeakyReLU()]
            channels = out
        body = nn.Sequential(*layers, nn.Flatten())
        with torch.no_grad():
            n = body(torch.zeros(1, c, h, w)).shape[1]
        return nn.Sequential(body, nn.Linear(n, features_dim))
    n = int(np.prod(shape))
    return nn.Sequential(nn.Flatten(), nn.Linear(n, 128), nn.LeakyReLU(), nn.Linear(128, features_dim))


class RNDRewardWrapper(VecEnvWrapper):
    """Add ``coef * normalised RND bonus`` to every step's reward; the bonus is also in ``info["intrinsic_reward"]``.

    :param venv: the training VecEnv (per-env Monitors inside it, so they never see the bonus).
    :param coef: weight of the normalised bonus relative to the task reward.
    :param gamma: discount of the intrinsic return used for normalisation.
    :param learning_rate: predictor Adam learning rate.
    :param update_proportion: fraction of each rollout's observations the predictor trains on.
    :param features_dim: embedding size of target and predictor.
    :param n_epochs: predictor epochs per update.
    :param batch_size: predictor minibatch size.
    :param seed: seeds the random target (so a run's bonus is reproducible).
    :param obs_key: Dict observation key of the image (default: the first 3-D Box).
    :param terminal_bootstrap: add the mean normalised intrinsic return (times ``coef * gamma``) at each
        termination, so ending an episode costs no bonus on average (module docstring).
    """

    def __init__(
        self,
        venv: VecEnv,
        *,
        coef: float = 0.5,
        gamma: float = 0.99,
        learning_rate: float = 1e-4,
        update_proportion: float = 0.25,
        features_dim: int = 128,
        n_epochs: int = 1,
        batch_size: int = 256,
        seed: int = 0,
        obs_key: str | None = None,
        terminal_bootstrap: bool = False,
    ) -> None:
        super().__init__(venv)
        if not coef >= 0:
            raise ValueError(f"RND coef must be >= 0, got {coef!r}")
        if not 0 < update_proportion <= 1:
            raise ValueError(f"RND update_proportion must be in (0, 1], got {update_proportion!r}")
        space, self.obs_key = image_space(venv.observation_space, obs_key, who="RND")
        self.shape = tuple(space.shape)
        self.coef = float(coef)
        self.gamma = float(gamma)
        self.update_proportion = float(update_proportion)
        self.n_epochs = int(n_epochs)
        self.batch_size = int(batch_size)
        self.terminal_bootstrap = bool(terminal_bootstrap)
        generator_state = torch.random.get_rng_state()
        torch.manual_seed(seed)  # the target's weights are the bonus's definition: make them a function of seed
        self.target = _embedding_net(self.shape, features_dim)
        self.predictor = _embedding_net(self.shape, features_dim)
        torch.random.set_rng_state(generator_state)
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.predictor.parameters(), lr=learning_rate)
        self.obs_rms = RunningMeanStd(shape=self.shape)
        self.ret_rms = RunningMeanStd(shape=())
        self._ret = np.zeros(self.num_envs, dtype=np.float64)
        self._buffer: list[np.ndarray] = []
        self._rng = np.random.default_rng(seed)
        self.last_loss = float("nan")

    # ------------------------------------------------------------------ bonus
    def _frames(self, obs: Any) -> np.ndarray:
        return np.asarray(obs[self.obs_key] if self.obs_key is not None else obs)

    def _whiten(self, frames: np.ndarray) -> torch.Tensor:
        x = (frames.astype(np.float32) - self.obs_rms.mean.astype(np.float32)) / np.sqrt(
            self.obs_rms.var.astype(np.float32) + 1e-8
        )
        x = torch.as_tensor(np.clip(x, -5.0, 5.0))
        return x.permute(0, 3, 1, 2) if x.ndim == 4 else x

    def bonus(self, frames: np.ndarray) -> np.ndarray:
        """Raw (unnormalised) prediction error per frame."""
        with torch.no_grad():
            x = self._whiten(frames)
            return (self.predictor(x) - self.target(x)).pow(2).mean(dim=1).numpy().astype(np.float64)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        frames = self._frames(obs).copy()
        # The bonus belongs to the state the action led to: for a finished episode that is the terminal
        # observation, not the next episode's first frame.
        terminated = np.zeros(len(dones), dtype=bool)
        for i in np.flatnonzero(dones):
            terminal = infos[i].get("terminal_observation")
            if terminal is not None:
                frames[i] = self._frames(terminal)
            terminated[i] = not infos[i].get("TimeLimit.truncated", False)
        self.obs_rms.update(frames.astype(np.float64))
        raw = self.bonus(frames)
        # Non-episodic intrinsic return (Burda et al.): exploration value does not stop at episode ends.
        self._ret = self._ret * self.gamma + raw
        self.ret_rms.update(self._ret)
        scale = np.sqrt(self.ret_rms.var + 1e-8)
        normalised = raw / scale
        if self.terminal_bootstrap:
            normalised = normalised + terminated * self.gamma * self.ret_rms.mean / scale
        for i, info in enumerate(infos):
            info["intrinsic_reward"] = float(normalised[i])
        self._buffer.append(frames)
        return obs, rewards + (self.coef * normalised).astype(rewards.dtype), dones, infos

    def reset(self) -> Any:
        return self.venv.reset()

    # ------------------------------------------------------------------ predictor training
    def update(self) -> float:
        """Train the predictor on a random share of the observations seen since the last update."""
        if not self._buffer:
            return self.last_loss
        frames = np.concatenate(self._buffer)
        self._buffer.clear()
        losses = []
        for _ in range(self.n_epochs):
            order = self._rng.permutation(len(frames))
            keep = order[: max(1, int(len(order) * self.update_proportion))]
            for start in range(0, len(keep), self.batch_size):
                x = self._whiten(frames[keep[start : start + self.batch_size]])
                loss = (self.predictor(x) - self.target(x)).pow(2).mean()
                self.optimizer.zero_grad()
                loss.backward()
                self.optimizer.step()
                losses.append(loss.item())
        self.last_loss = float(np.mean(losses))
        return self.last_loss

    # ------------------------------------------------------------------ checkpointing
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue the same bonus after a resume."""
        return {
            "target": self.target.state_dict(),
            "predictor": self.predictor.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "obs_rms": (self.obs_rms.mean, self.obs_rms.var, self.obs_rms.count),
            "ret_rms": (self.ret_rms.mean, self.ret_rms.var, self.ret_rms.count),
            "ret": self._ret,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.target.load_state_dict(state["target"])
        self.predictor.load_state_dict(state["predictor"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.obs_rms.mean, self.obs_rms.var, self.obs_rms.count = state["obs_rms"]
        self.ret_rms.mean, self.ret_rms.var, self.ret_rms.count = state["ret_rms"]
        ret = np.asarray(state["ret"], dtype=np.float64)
        self._ret = ret if ret.shape == self._ret.shape else np.zeros_like(self._ret)


class RNDCallback(BaseCallback):
    """Train the RND predictor once per rollout and log the bonus."""

    def __init__(self, rnd: RNDRewardWrapper) -> None:
        super().__init__()
        self.rnd = rnd
        self._bonus: list[float] = []

    def _on_step(self) -> bool:
        infos = self.locals.get("infos", [])
        self._bonus.extend(float(i.get("intrinsic_reward", 0.0)) for i in infos)
        return True

    def _on_rollout_end(self) -> None:
        loss = self.rnd.update()
        self.logger.record("rnd/predictor_loss", loss)
        if self._bonus:
            self.logger.record("rnd/intrinsic_reward", float(np.mean(self._bonus)))
        self._bonus.clear()
