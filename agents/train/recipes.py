"""Training recipes: RL-Zoo-style YAML, one section per env family (or id), resolved into learner kwargs.

``agents/train/default.yaml`` is the CPU-efficient recipe and ``agents/train/paper.yaml`` reproduces the paper's
code; ``--recipe PATH.yaml`` takes any file of the same shape. A section holds

* ``algo`` (``RecurrentPPO``, the default, or SB3's feed-forward ``PPO``) and ``policy`` (an SB3 policy name of
  that algo: ``CnnLstmPolicy``, ``MlpLstmPolicy``... for RecurrentPPO, ``MlpPolicy``, ``CnnPolicy``... for PPO);
* every other keyword of the algo (``n_steps``, ``batch_size``, ``gamma``, ...), passed through unchanged,
  except ``batch_size: rollout``, which means the whole ``n_steps x n_envs`` rollout at whatever ``n_envs`` the run
  has (see :meth:`Recipe.learner_kwargs`);
* ``policy_kwargs``, where ``*_class`` values are ``module:attr`` strings (``torch.nn:ReLU``,
  ``tolman.agents.learners.networks:CompactCNN``) instead of RL Zoo's ``eval``-ed Python, so a recipe file can never
  run code;
* tolman keys: ``env_kwargs`` (e.g. frame size), ``eval`` (``episodes``, ``deterministic``),
  ``rnd`` (the intrinsic-reward settings of :mod:`tolman.agents.learners.rnd`, used by the ``rnd`` schedule) and
  ``n_envs`` (optional; the trainer defaults to the CPU count), ``normalize`` (optional VecNormalize settings;
  reward normalisation keeps PPO's value targets O(1) when the task pays +10), ``minibatch`` (optional:
  shuffled whole-sequence minibatches, e.g. ``{sequences: chunks, length: 32, count: 4}`` with ``count`` the
  minibatches per epoch; it replaces ``batch_size`` and makes the learner ``SequencePPO``, see
  :mod:`tolman.agents.learners.sequence_buffer`), ``threads`` (torch threads per phase, ``{rollout: 1, update: auto}``
  by default: updates on 1 thread or all cores, whichever is faster; see :mod:`tolman.agents.train.threads`),
  ``vec_env`` (the training vector env, ``{kind: shared, workers: auto}`` by default; see
  :func:`tolman.agents.train.envs.make_vec_env`), ``action_prior`` (optional: the untrained policy's action
  probabilities by action index, e.g. ``[0.7, 0.15, 0.15]``; see :mod:`tolman.agents.learners.action_prior`),
  ``entropy_floor`` (optional, nats: the entropy bonus pays only below it, ``ent_coef * mean(min(H, floor))``, and
  needs ``ent_coef > 0``; see :mod:`tolman.agents.learners.entropy_floor`), ``action_floor`` (optional: the uniform
  share mixed into a discrete policy, e.g. ``0.1``, so that every action keeps a probability of at least
  ``0.1 / n``; the policy becomes its ``Floor*`` class, see :mod:`tolman.agents.learners.action_floor`),
  ``prior_kl`` (optional: the coefficient of a ``KL(pi || action_prior)`` penalty, uniform prior without an
  ``action_prior``, e.g. ``0.03``; it needs ``ent_coef > 0``, see :mod:`tolman.agents.learners.prior_kl`),
  ``outcome_aux`` (optional: an auxiliary loss that teaches the features whether a step's episode ends within
  ``horizon`` steps in success, in failure or not, on a rebalanced sample of each rollout, ``{coef: 1.0,
  horizon: 4}`` by default; it needs ``minibatch`` and the ``CompactCNN`` extractor, see
  :mod:`tolman.agents.learners.outcome_aux`), ``rollout_switch`` (optional: shorter rollouts from a step on,
  ``{at: 50000, n_steps: 32}``, where ``n_steps`` divides the section's; it needs ``minibatch``, see
  :mod:`tolman.agents.learners.rollout_switch`), ``augment`` (optional: per-episode colour jitter of the training
  frames, ``{channel_gain: 0.3, brightness: 0.1, p: 1.0}``, depth channels untouched, evaluations clean; see
  :mod:`tolman.agents.learners.augment`).

A section is looked up by the env's id, then by its spec's ``family`` (``maze``, ``room``; see
:class:`tolman.spec.MazeSpec`), then, for an env without a tolman spec whose observation space is a flat ``Box``
(not an image; e.g. LunarLander's 8 numbers, trained with ``--potential``), the ``vector`` section
(:data:`VECTOR_SECTION`), then the ``"*"`` fallback that every built-in recipe file has, so a maze registered from
a user's own module trains with any recipe. YAML merge keys (``<<: *maze``) share values
between sections. The section used is recorded (``Recipe.section``, and so in every manifest).
"""

from __future__ import annotations

import copy
import inspect
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from tolman.references import import_reference
from tolman.validation import positive_int

__all__ = ["BUILTIN_RECIPES", "ROLLOUT_BATCH", "VECTOR_SECTION", "Recipe", "is_vector_space", "load_recipe",
           "recipe_path", "section_key"]

#: Built-in recipe names -> YAML file next to this module.
BUILTIN_RECIPES: dict[str, str] = {"default": "default.yaml", "paper": "paper.yaml"}
_ALGOS = ("RecurrentPPO", "PPO")
#: The section for an env without a tolman spec whose observations are a flat (non-image) ``Box``.
VECTOR_SECTION = "vector"
_TOLMAN_KEYS = ("algo", "policy", "policy_kwargs", "env_kwargs", "eval", "rnd", "n_envs", "normalize", "minibatch",
                "threads", "vec_env", "action_prior", "entropy_floor",
                "action_floor", "prior_kl", "outcome_aux", "rollout_switch", "augment")
#: ``batch_size`` value meaning "the whole rollout" (n_steps x n_envs).
ROLLOUT_BATCH = "rollout"
_NORMALIZE_KEYS = {"norm_obs": False, "norm_reward": True, "clip_reward": 10.0}
_EVAL_KEYS = {"episodes": 12, "deterministic": False}
#: Torch threads while env workers step (rollout) and while they idle (update). "auto" because all cores win only
#: when no other process holds one (measured: see tolman.agents.train.threads).
_THREADS_KEYS = {"rollout": 1, "update": "auto"}
#: The training vector env: ``kind`` (shared | subproc | dummy, see make_vec_env) and, for ``shared``, its blocks
#: of envs, one process each ("auto": one per CPU, capped at n_envs), the first stepped by the trainer itself
#: (``in_process``). "shared" because it rolls out fastest on a small CPU (docs/benchmarks.md, "tolman bench train").
_VEC_ENV_KEYS = {"kind": "shared", "workers": "auto", "in_process": True}
_RND_KEYS = {
    "coef": 0.5,
    "gamma": 0.99,
    "learning_rate": 1e-4,
    "update_proportion": 0.25,
    "features_dim": 128,
    "n_epochs": 1,
    "batch_size": 256,
    # On: a positive bonus with one episodic value head pays the agent to avoid ending episodes, which collapsed
    # RoomSeen to spinning in place (docs/training.md, "RND on the rooms"); the bootstrap restores Burda's
    # non-episodic reading.
    "terminal_bootstrap": True,
}


@dataclass(frozen=True)
class Recipe:
    """One env's section of a recipe file, validated.

    :ivar name: ``default``, ``paper`` or the YAML path given.
    :ivar env_id: the section's env id (the requested id, also when the ``"*"`` fallback supplied it).
    :ivar algo: learner class name.
    :ivar policy: SB3 policy name.
    :ivar hyperparams: RecurrentPPO keyword arguments except ``policy_kwargs``.
    :ivar policy_kwargs: as written in YAML (``*_class`` still strings); see :meth:`resolved_policy_kwargs`.
    :ivar env_kwargs: extra env constructor kwargs (training and evaluation).
    :ivar eval: evaluation settings (``episodes``, ``deterministic``).
    :ivar rnd: RND settings (``coef`` and the predictor's training settings).
    :ivar n_envs: parallel envs, or None for the CPU count.
    :ivar normalize: VecNormalize settings (``norm_obs``, ``norm_reward``, ``clip_reward``), or None for none.
    :ivar minibatch: shuffled whole-sequence minibatches (a validated ``MinibatchSpec`` mapping), or None for
        sb3-contrib's own minibatches (``batch_size``).
    :ivar threads: torch threads ``{"rollout": n | "all", "update": n | "all" | "auto"}`` as written; see
        :meth:`torch_threads`.
    :ivar vec_env: the training vector env ``{"kind": "shared" | "subproc" | "dummy", "workers": n | "auto",
        "in_process": bool}``; see :meth:`vec_env_workers`.
    :ivar action_prior: the untrained policy's action probabilities (by action index), or None for SB3's uniform
        start; see :mod:`tolman.agents.learners.action_prior`.
    :ivar entropy_floor: nats below which the entropy bonus pays (above it, no entropy gradient), or None for
        PPO's own bonus; see :mod:`tolman.agents.learners.entropy_floor`.
    :ivar action_floor: the uniform share mixed into the policy's action distribution, or None for none; see
        :meth:`learner_policy` and :mod:`tolman.agents.learners.action_floor`.
    :ivar prior_kl: the coefficient of the ``KL(pi || action_prior)`` penalty, or None for none; see
        :mod:`tolman.agents.learners.prior_kl`.
    :ivar outcome_aux: the auxiliary outcome task ``{coef, horizon}`` (does a step's episode end within ``horizon``
        steps in success, in failure, or not), validated, or None for none; see
        :mod:`tolman.agents.learners.outcome_aux`.
    :ivar rollout_switch: ``{at, n_steps}``: rollouts of ``n_steps`` from the first rollout boundary at or after
        ``at`` on, validated, or None for none; see :mod:`tolman.agents.learners.rollout_switch`.
    :ivar augment: per-episode colour jitter of the training frames ``{channel_gain, brightness, p}``, validated,
        or None for none; see :mod:`tolman.agents.learners.augment`.
    :ivar source: the YAML file the section came from.
    :ivar section: the section's key in that file (the env id, its family, or ``"*"``).
    """

    name: str
    env_id: str
    algo: str
    policy: str
    hyperparams: dict[str, Any]
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    eval: dict[str, Any] = field(default_factory=lambda: dict(_EVAL_KEYS))
    rnd: dict[str, Any] = field(default_factory=lambda: dict(_RND_KEYS))
    n_envs: int | None = None
    normalize: dict[str, Any] | None = None
    minibatch: dict[str, Any] | None = None
    threads: dict[str, Any] = field(default_factory=lambda: dict(_THREADS_KEYS))
    vec_env: dict[str, Any] = field(default_factory=lambda: dict(_VEC_ENV_KEYS))
    action_prior: tuple[float, ...] | None = None
    entropy_floor: float | None = None
    action_floor: float | None = None
    prior_kl: float | None = None
    outcome_aux: dict[str, Any] | None = None
    rollout_switch: dict[str, int] | None = None
    augment: dict[str, float] | None = None
    source: str = ""
    section: str = ""

    @property
    def gamma(self) -> float:
        """The learner's discount, which the trainer also passes to the env as ``shaping_gamma``."""
        return float(self.hyperparams.get("gamma", 0.99))

    @property
    def n_steps(self) -> int:
        """Steps per env per rollout: the recipe's ``n_steps``, else the learner's own default."""
        return _n_steps(self.algo, self.hyperparams)

    def budget_timesteps(self, steps: int, n_envs: int) -> int:
        """The ``num_timesteps`` a run of budget ``steps`` with ``n_envs`` envs ends at, resumed or not: the first
        rollout boundary >= ``steps``, on the shorter rollouts' grid when a ``rollout_switch`` lands before it."""
        from tolman.agents.learners.rollout_switch import RolloutSwitch, budget_with_switch

        switch = RolloutSwitch.parse(self.rollout_switch) if self.rollout_switch is not None else None
        return budget_with_switch(steps, self.n_steps * int(n_envs), switch, int(n_envs))

    def learner_kwargs(self, n_envs: int) -> dict[str, Any]:
        """RecurrentPPO keyword arguments for a run with ``n_envs`` envs: ``hyperparams`` with ``batch_size:
        rollout`` resolved to ``n_steps * n_envs``.

        Why a whole-rollout batch is worth a name: sb3-contrib's recurrent buffer cuts minibatches as contiguous
        env-major slices, so a batch smaller than the rollout holds only a few envs' episodes (see
        ``agents/train/default.yaml``), and a literal number would silently change meaning with ``--n-envs``.
        """
        kwargs = copy.deepcopy(self.hyperparams)
        if kwargs.get("batch_size") == ROLLOUT_BATCH:
            kwargs["batch_size"] = self.n_steps * int(n_envs)
        if self.minibatch is not None:
            from tolman.agents.learners.sequence_buffer import MinibatchSpec

            spec = MinibatchSpec.parse(self.minibatch)
            spec.check_fits(self.n_steps, int(n_envs))  # before the envs start, not at the first update
            if self.rollout_switch is not None:  # and the shorter rollouts' fit, not at the switch
                spec.check_fits(int(self.rollout_switch["n_steps"]), int(n_envs))
            kwargs["minibatch"] = spec.to_dict()
        if self.outcome_aux is not None:
            kwargs["outcome_aux"] = dict(self.outcome_aux)
        if self.rollout_switch is not None:
            kwargs["rollout_switch"] = dict(self.rollout_switch)
        return kwargs

    def algo_class(self) -> type:
        """The learner class for :meth:`learner_kwargs`: sb3-contrib's ``RecurrentPPO``, or
        :class:`~tolman.agents.learners.sequence_ppo.SequencePPO` (its subclass) when the recipe sets ``minibatch``,
        or SB3's ``PPO`` for ``algo: PPO``. Load a checkpoint with the same class, ``recipe.algo_class().load(path,
        ...)``, so its minibatches come back too."""
        if self.algo == "PPO":
            from stable_baselines3 import PPO

            return PPO
        if self.minibatch is not None:
            from tolman.agents.learners.sequence_ppo import SequencePPO

            return SequencePPO
        from sb3_contrib import RecurrentPPO

        return RecurrentPPO

    def torch_threads(self) -> dict[str, int | str]:
        """The arguments of :class:`~tolman.agents.train.threads.ThreadSwitch` on this machine: ``{"rollout_threads": R,
        "update_threads": U}``, ``"all"`` resolved to the CPU count (``U`` may be ``"auto"``). The counts a run
        actually used are ``ThreadSwitch.used``, for its manifest."""
        return {"rollout_threads": _resolve_threads(self.threads["rollout"], "threads.rollout"),
                "update_threads": _resolve_threads(self.threads["update"], "threads.update", allow_auto=True)}

    def vec_env_workers(self) -> int | None:
        """Blocks of a ``shared`` vector env: the number written, or None for ``auto`` (the CPU count)."""
        workers = self.vec_env["workers"]
        return None if workers == "auto" else int(workers)

    def learner_policy(self) -> str | type:
        """The learner's ``policy`` argument: the recipe's policy name, or its ``Floor*`` class under
        ``action_floor`` (whose :meth:`resolved_policy_kwargs` then carry the floor)."""
        if self.action_floor is None:
            return self.policy
        from tolman.agents.learners.action_floor import floored_policy_class

        return floored_policy_class(self.policy)

    def resolved_policy_kwargs(self) -> dict[str, Any]:
        """``policy_kwargs`` with every ``*_class`` string replaced by the class it names (and ``action_floor``
        added when the recipe sets it: a keyword of the ``Floor*`` policy, saved with the model)."""
        kwargs = _resolve_classes(copy.deepcopy(self.policy_kwargs))
        if self.action_floor is not None:
            kwargs["action_floor"] = self.action_floor
        if self.outcome_aux is not None:  # the head the auxiliary task trains, in the extractor (so it is saved)
            from tolman.agents.learners.outcome_aux import OUTCOMES

            kwargs["features_extractor_kwargs"] = {**kwargs.get("features_extractor_kwargs", {}),
                                                   "outcome_classes": len(OUTCOMES)}
        return kwargs

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form for the run manifest."""
        return {
            "name": self.name,
            "source": self.source,
            "section": self.section,
            "env_id": self.env_id,
            "algo": self.algo,
            "policy": self.policy,
            "hyperparams": copy.deepcopy(self.hyperparams),
            "policy_kwargs": copy.deepcopy(self.policy_kwargs),
            "env_kwargs": copy.deepcopy(self.env_kwargs),
            "eval": dict(self.eval),
            "rnd": dict(self.rnd),
            "n_envs": self.n_envs,
            "normalize": dict(self.normalize) if self.normalize is not None else None,
            "minibatch": dict(self.minibatch) if self.minibatch is not None else None,
            "threads": dict(self.threads),
            "vec_env": dict(self.vec_env),
            "action_prior": list(self.action_prior) if self.action_prior is not None else None,
            "entropy_floor": self.entropy_floor,
            "action_floor": self.action_floor,
            "prior_kl": self.prior_kl,
            "outcome_aux": dict(self.outcome_aux) if self.outcome_aux is not None else None,
            "rollout_switch": dict(self.rollout_switch) if self.rollout_switch is not None else None,
            "augment": dict(self.augment) if self.augment is not None else None,
        }


def recipe_path(name_or_path: str) -> Path:
    """The YAML file behind a built-in name or a path; :raises ValueError: no such file."""
    if name_or_path in BUILTIN_RECIPES:
        return Path(__file__).with_name(BUILTIN_RECIPES[name_or_path])
    path = Path(name_or_path)
    if not path.is_file():
        raise ValueError(
            f"recipe {name_or_path!r} is neither a built-in ({', '.join(BUILTIN_RECIPES)}) nor an existing YAML file"
        )
    return path


def _import_object(spec: str) -> Any:
    return import_reference(spec, "class reference", example="package.module:Name")


def _resolve_classes(kwargs: dict[str, Any]) -> dict[str, Any]:
    for key, value in kwargs.items():
        if key.endswith("_class") and isinstance(value, str):
            kwargs[key] = _import_object(value)
        elif key.endswith("_kwargs") and isinstance(value, dict):
            _resolve_classes(value)
    return kwargs


def _learner_signature(algo: str) -> inspect.Signature:
    from sb3_contrib import RecurrentPPO
    from stable_baselines3 import PPO

    return inspect.signature({"RecurrentPPO": RecurrentPPO, "PPO": PPO}[algo].__init__)


def _learner_params(algo: str) -> set[str]:
    return set(_learner_signature(algo).parameters) - {"self", "policy", "env", "policy_kwargs"}


def _learner_defaults(algo: str) -> dict[str, Any]:
    return {name: p.default for name, p in _learner_signature(algo).parameters.items()
            if p.default is not inspect.Parameter.empty}


def _n_steps(algo: str, hyperparams: dict[str, Any]) -> int:
    """A section's steps per env per rollout: its ``n_steps``, else the learner's own default."""
    return int(hyperparams.get("n_steps", _learner_defaults(algo)["n_steps"]))


def _require_ent_coef(hyperparams: dict[str, Any], algo: str, key: str, why: str, where: str) -> None:
    """:raises ValueError: the section's ``ent_coef`` (or the learner's default) is not > 0, which ``key`` needs."""
    ent_coef = hyperparams.get("ent_coef", _learner_defaults(algo)["ent_coef"])
    if isinstance(ent_coef, bool) or not isinstance(ent_coef, int | float) or ent_coef <= 0:
        raise ValueError(f"{where}: {key} needs ent_coef > 0 ({why}), got {ent_coef!r}")


def _resolve_threads(value: Any, name: str, allow_auto: bool = False) -> int | str:
    from tolman.agents.train.threads import resolve_threads  # imports torch: only once a recipe is loaded

    return resolve_threads(value, name, allow_auto=allow_auto)


def _merge_defaults(label: str, given: Any, defaults: dict[str, Any], where: str) -> dict[str, Any]:
    if given is None:
        return dict(defaults)
    if not isinstance(given, dict):
        raise ValueError(f"{where}: {label} must be a mapping, got {given!r}")
    unknown = sorted(set(given) - set(defaults))
    if unknown:
        raise ValueError(f"{where}: unknown {label} keys {unknown}; known: {sorted(defaults)}")
    return {**defaults, **given}


def _check_vec_env(vec_env: dict[str, Any], where: str) -> None:
    from tolman.agents.train.config import VEC_ENV_KINDS

    if vec_env["kind"] not in VEC_ENV_KINDS:
        raise ValueError(f"{where}: vec_env.kind must be one of {', '.join(VEC_ENV_KINDS)}, got {vec_env['kind']!r}")
    if vec_env["workers"] != "auto":
        positive_int(f"{where}: vec_env.workers", vec_env["workers"])
    if not isinstance(vec_env["in_process"], bool):
        raise ValueError(f"{where}: vec_env.in_process must be true or false, got {vec_env['in_process']!r}")


def is_vector_space(space: Any) -> bool:
    """Whether ``space`` is a ``Box`` that SB3 does not take for an image (the ``vector`` section's rule)."""
    from gymnasium import spaces
    from stable_baselines3.common.preprocessing import is_image_space

    return isinstance(space, spaces.Box) and not is_image_space(space, check_channels=False)


def section_key(data: dict[str, Any], env_id: str, observation_space: Any = None) -> str | None:
    """Which section of a recipe file applies to ``env_id``: its own id, else its spec's ``family``
    (``maze``, ``room``), else, for an env without a spec whose ``observation_space`` is given and a flat ``Box``
    (:func:`is_vector_space`), the :data:`VECTOR_SECTION`, else the ``"*"`` fallback; None when the file has none
    of them."""
    from tolman.registry import get_spec

    spec = get_spec(env_id)
    bare = spec.id if spec is not None else env_id.rpartition(":")[2]
    vector = spec is None and observation_space is not None and is_vector_space(observation_space)
    for key in (bare, spec.family if spec is not None else None, VECTOR_SECTION if vector else None, "*"):
        if key is not None and key in data:
            return key
    return None


def load_recipe(name_or_path: str, env_id: str, observation_space: Any = None) -> Recipe:
    """Load and validate ``env_id``'s section of a recipe (``observation_space``: see :func:`section_key`).

    :raises ValueError: missing file, unreadable YAML, no section for ``env_id``, unknown keys, or a
        ``*_class`` reference that does not import. The check happens before any env is built.
    """
    path = recipe_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"cannot read recipe {str(path)!r}: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise ValueError(f"recipe {str(path)!r} must be a mapping of env id -> settings")
    section_name = section_key(data, env_id, observation_space)
    if section_name is None:
        envs = ", ".join(str(k) for k in data if not str(k).startswith("."))
        raise ValueError(f"recipe {name_or_path!r} has no section for {env_id!r}, its family or '*' (it has: {envs})")
    section = data[section_name]
    if not isinstance(section, dict):
        raise ValueError(f"recipe {name_or_path!r}: section {section_name!r} must be a mapping")
    where = f"recipe {name_or_path!r} [{section_name}]"
    section = copy.deepcopy(section)
    algo = str(section.get("algo", "RecurrentPPO"))
    if algo not in _ALGOS:
        raise ValueError(f"{where}: algo {algo!r} is not supported; known: {', '.join(_ALGOS)}")
    if "policy" not in section:
        raise ValueError(f"{where}: missing 'policy'")
    hyperparams = {k: v for k, v in section.items() if k not in _TOLMAN_KEYS}
    unknown = sorted(set(hyperparams) - _learner_params(algo))
    if unknown:
        raise ValueError(f"{where}: unknown {algo} keys {unknown}")
    batch = hyperparams.get("batch_size")
    if batch is not None and batch != ROLLOUT_BATCH and (isinstance(batch, bool) or not isinstance(batch, int)
                                                        or batch < 2):
        raise ValueError(f"{where}: batch_size must be an int >= 2 or {ROLLOUT_BATCH!r}, got {batch!r}")
    minibatch = section.get("minibatch")
    if minibatch is not None and algo != "RecurrentPPO":
        raise ValueError(f"{where}: minibatch (whole-sequence minibatches) needs algo RecurrentPPO, not {algo}")
    if minibatch is not None:
        from tolman.agents.learners.sequence_buffer import MinibatchSpec

        minibatch = MinibatchSpec.parse(minibatch, f"{where}: minibatch").to_dict()
        if "batch_size" in hyperparams:
            raise ValueError(f"{where}: minibatch replaces batch_size (sb3-contrib's contiguous slices); "
                             "set only one of them")
    threads = _merge_defaults("threads", section.get("threads"), _THREADS_KEYS, where)
    for phase, value in threads.items():
        _resolve_threads(value, f"{where}: threads.{phase}", allow_auto=phase == "update")
    vec_env = _merge_defaults("vec_env", section.get("vec_env"), _VEC_ENV_KEYS, where)
    _check_vec_env(vec_env, where)
    for key in ("seed", "device", "verbose", "tensorboard_log", "_init_setup_model"):
        if key in hyperparams:
            raise ValueError(f"{where}: {key!r} is set by the trainer, not the recipe")
    policy_kwargs = section.get("policy_kwargs") or {}
    env_kwargs = section.get("env_kwargs") or {}
    for label, value in (("policy_kwargs", policy_kwargs), ("env_kwargs", env_kwargs)):
        if not isinstance(value, dict):
            raise ValueError(f"{where}: {label} must be a mapping, got {value!r}")
    for key in ("reward", "shaping_gamma"):
        if key in env_kwargs:
            raise ValueError(f"{where}: env_kwargs.{key} is set by the schedule / the learner's gamma")
    n_envs = section.get("n_envs")
    if n_envs is not None:
        positive_int(f"{where}: n_envs", n_envs)
    action_prior = section.get("action_prior")
    if action_prior is not None:
        from tolman.agents.learners.action_prior import parse_action_prior

        action_prior = parse_action_prior(action_prior, f"{where}: action_prior")
    entropy_floor = section.get("entropy_floor")
    if entropy_floor is not None:
        from tolman.agents.learners.entropy_floor import parse_entropy_floor

        entropy_floor = parse_entropy_floor(entropy_floor, f"{where}: entropy_floor")
        _require_ent_coef(hyperparams, algo, "entropy_floor", "the bonus it bounds", where)
    prior_kl = section.get("prior_kl")
    if prior_kl is not None:
        from tolman.agents.learners.prior_kl import parse_prior_kl

        prior_kl = parse_prior_kl(prior_kl, f"{where}: prior_kl")
        _require_ent_coef(hyperparams, algo, "prior_kl", "the loss term it rides on", where)
    outcome_aux = section.get("outcome_aux")
    if outcome_aux is not None:
        from tolman.agents.learners.networks import CompactCNN
        from tolman.agents.learners.outcome_aux import OutcomeAux

        outcome_aux = OutcomeAux.parse(outcome_aux, f"{where}: outcome_aux").to_dict()
        if minibatch is None:
            raise ValueError(f"{where}: outcome_aux runs in SequencePPO's update; it needs minibatch "
                             "(e.g. {sequences: chunks, length: 32, count: 4})")
        extractor = (section.get("policy_kwargs") or {}).get("features_extractor_class")
        if extractor is None or _resolve_classes({"features_extractor_class": extractor}).get(
                "features_extractor_class") is not CompactCNN:
            raise ValueError(f"{where}: outcome_aux trains an outcome head in the features extractor; it needs "
                             f"policy_kwargs.features_extractor_class tolman.agents.learners.networks:CompactCNN, "
                             f"got {extractor!r}")
    rollout_switch = section.get("rollout_switch")
    if rollout_switch is not None:
        from tolman.agents.learners.rollout_switch import RolloutSwitch

        rollout_switch = RolloutSwitch.parse(rollout_switch, f"{where}: rollout_switch",
                                             base_n_steps=_n_steps(algo, hyperparams)).to_dict()
        if minibatch is None:
            raise ValueError(f"{where}: rollout_switch replaces SequencePPO's rollout buffer; it needs minibatch "
                             "(e.g. {sequences: chunks, length: 32, count: 4})")
    augment = section.get("augment")
    if augment is not None:
        from tolman.agents.learners.augment import Augment

        augment = Augment.parse(augment, f"{where}: augment").to_dict()
    action_floor = section.get("action_floor")
    if action_floor is not None:
        from tolman.agents.learners.action_floor import floored_policy_class, parse_action_floor

        action_floor = parse_action_floor(action_floor, f"{where}: action_floor")
        try:
            floored_policy_class(str(section["policy"]))
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
    recipe = Recipe(
        name=name_or_path,
        env_id=env_id,
        algo=algo,
        policy=str(section["policy"]),
        hyperparams=hyperparams,
        policy_kwargs=policy_kwargs,
        env_kwargs=env_kwargs,
        eval=_merge_defaults("eval", section.get("eval"), _EVAL_KEYS, where),
        rnd=_merge_defaults("rnd", section.get("rnd"), _RND_KEYS, where),
        n_envs=n_envs,
        normalize=(_merge_defaults("normalize", section["normalize"], _NORMALIZE_KEYS, where)
                   if section.get("normalize") is not None else None),
        minibatch=minibatch,
        threads=threads,
        vec_env=vec_env,
        action_prior=action_prior,
        entropy_floor=entropy_floor,
        action_floor=action_floor,
        prior_kl=prior_kl,
        outcome_aux=outcome_aux,
        rollout_switch=rollout_switch,
        augment=augment,
        source=str(path),
        section=str(section_name),
    )
    recipe.resolved_policy_kwargs()  # fail now on a bad class reference, not after the envs spawned
    return recipe
