"""``final-eval``: one large evaluation of a trained run's checkpoint, for its headline success figure.

Why: the trainer's periodic evaluations are small (the mazes' 12 episodes, 4 per goal), so one run's final
success moves in steps of 8.3 points and its evaluation noise is as large as the spread between runs (issue 26).
They are what time-to-learn needs (an evaluation every ``eval_every`` steps); a run's *final* figure needs many
episodes once. This probe runs them on the chosen checkpoints (by default the last), under the run's own held-out
split, with the trainer's evaluation code (:class:`~tolman.agents.train.evaluation.HeldOutEvaluator`):

* **episodes**: ``3 × episodes_per_goal`` (default :data:`EPISODES_PER_GOAL`, 30), rounded up as every
  evaluation is, so that each of the 12 lanes runs as many (90 -> 96). A per-goal split (the cross maze) gives
  goals 0, 1 and 2 a third each, so its trained and held-out groups have 64 and 32 episodes; the rooms and the
  playroom get the same total;
* **episode limit**: the tight limit (default :data:`~tolman.agents.train.evaluation.DEFAULT_TIGHT_LIMIT`, 500
  steps) is the cap, so ``success_rate`` *is* success within the tight limit and an evaluation costs at most
  ``90 × 500`` env steps; a run whose episodes all time out costs the most (about a minute on one core);
* **episode seed**: :func:`final_eval_seed` of the run's seed, never the periodic evaluations' seed, so these
  episodes are new ones and not the 12 the run was watched on;
* **actions**: sampled or greedy as the run's periodic evaluations were (its manifest's
  ``evaluation.deterministic``), with the newest protocol version (only running lanes are forwarded).

Writes ``probes/final_eval.csv``: eval.csv's columns (:data:`~tolman.agents.train.evaluation.EVAL_COLUMNS`) plus
``seed`` and the exact (Clopper–Pearson) 95 % interval of ``success_rate`` (:data:`COLUMNS`), one row per
(checkpoint step, goal group). ``tolman leaderboard`` reads the last step's row of the run's primary goal group
as ``final_eval_success`` (pooled over seeds as IQM with CIs like every metric), and ``tolman sweep`` runs it on
each trial's final checkpoint when a preset lists ``probes: [final-eval]``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from tolman.agents.leaderboard.tables import clopper_pearson
from tolman.agents.rundir.files import atomic_write_csv
from tolman.agents.train.envs import eval_split_for
from tolman.agents.train.evaluation import (
    DEFAULT_TIGHT_LIMIT,
    EVAL_COLUMNS,
    EVAL_PROTOCOL_VERSION,
    HeldOutEvaluator,
    ModelActor,
    eval_seed,
)
from tolman.probes.defaults import FINAL_EVAL_CSV
from tolman.probes.loader import ProbeRun, as_run
from tolman.validation import positive_int
from tolman.wrappers import RewardWrapperSpec

__all__ = ["COLUMNS", "CSV", "EPISODES_PER_GOAL", "FINAL_EVAL_SEED_SHIFT", "final_eval", "final_eval_seed", "probe"]

#: The table this probe writes into ``RUN_DIR/probes/``.
CSV = FINAL_EVAL_CSV
COLUMNS = (*EVAL_COLUMNS, "seed", "success_ci_low", "success_ci_high")
#: Episodes per goal of the cross maze (three goals: 90 in all), and a third of every other env's episodes: 30 per
#: goal is the issue's "at least 30 episodes per goal"; a 0.5 success rate then has a ±0.18 exact interval per goal.
EPISODES_PER_GOAL = 30
#: The final evaluation's episodes are seeded ``eval_seed(run seed) + FINAL_EVAL_SEED_SHIFT``: another stream
#: than the periodic evaluations' (``eval_seed``) and than any training seed.
FINAL_EVAL_SEED_SHIFT = 7_919


def final_eval_seed(run_seed: int) -> int:
    """The seed of the final evaluation's episodes of a run of seed ``run_seed``."""
    return eval_seed(run_seed) + FINAL_EVAL_SEED_SHIFT


def probe(run: ProbeRun | str | Path, checkpoints: str = "last", *, episodes_per_goal: int = EPISODES_PER_GOAL,
          episode_limit: int | None = None, progress: bool = True) -> list[dict[str, Any]]:
    """``tolman probe final-eval RUN_DIR --checkpoints CHECKPOINTS`` on one run (a :class:`ProbeRun` or a RUN_DIR):
    the rows, written into ``RUN_DIR/probes/final_eval.csv``."""
    run = as_run(run)
    return final_eval(run, run.select(checkpoints), episodes_per_goal=episodes_per_goal,
                      episode_limit=episode_limit, progress=progress)


def evaluator_for(run: ProbeRun, *, episodes_per_goal: int = EPISODES_PER_GOAL,
                  episode_limit: int | None = None) -> HeldOutEvaluator:
    """The final evaluation's :class:`HeldOutEvaluator` for ``run`` (see the module docstring), writing nowhere.

    :raises ValueError: a non-positive ``episodes_per_goal`` or ``episode_limit``, naming the option.
    """
    per_goal = positive_int("--episodes-per-goal", episodes_per_goal)
    limit = DEFAULT_TIGHT_LIMIT if episode_limit is None else positive_int("--episode-limit", episode_limit)
    env = run.manifest["env"]
    env_id, env_kwargs = str(env["id"]), dict(env.get("kwargs") or {})
    split = eval_split_for(env_id)
    max_steps = env.get("max_episode_steps")  # eval_protocol caps the limit at it
    deterministic = bool((run.manifest.get("evaluation") or {}).get("deterministic", False))
    return HeldOutEvaluator(
        split, env_kwargs, max_episode_steps=None if max_steps is None else int(max_steps), episodes=3 * per_goal,
        deterministic=deterministic, seed=final_eval_seed(run.seed), csv_path=run.probe_dir / CSV,
        episode_limit=limit, tight_limit=limit, held_out_goal=split.held_out_goal(env_id, env_kwargs),
        wrapper=RewardWrapperSpec.from_dict(run.manifest.get("reward_wrapper")), version=EVAL_PROTOCOL_VERSION,
    )


def final_eval(run: ProbeRun, steps: list[int], *, episodes_per_goal: int = EPISODES_PER_GOAL,
               episode_limit: int | None = None, progress: bool = True) -> list[dict[str, Any]]:
    """Rows per (checkpoint, goal group), written into ``RUN_DIR/probes/final_eval.csv``."""
    from tolman.agents.evaluate.policies import load_sb3_model

    if run.is_external:
        raise ValueError(f"final-eval needs a run tolman trained; {run.run_dir} is a `tolman evaluate` run, which is "
                         "its own evaluation: run `tolman evaluate --episodes N` again instead")
    if not steps:
        raise ValueError(f"--checkpoints: no checkpoint of {run.run_dir} chosen")
    evaluator = evaluator_for(run, episodes_per_goal=episodes_per_goal, episode_limit=episode_limit)
    rows: list[dict[str, Any]] = []
    try:
        for step in tqdm(steps, desc=f"final-eval {run.name}", unit="ckpt", disable=not progress, leave=False):
            # PPO or RecurrentPPO, by what the zip holds: the trainer's `algo: PPO` runs are evaluated too.
            model = load_sb3_model(run.checkpoint_path(step), str(run.checkpoint_path(step)))
            for row in evaluator.measure(step, ModelActor(model, evaluator.deterministic)):
                low, high = clopper_pearson(row["success_rate"], row["n_episodes"])
                rows.append({**row, "seed": evaluator.seed, "success_ci_low": low, "success_ci_high": high})
    finally:
        evaluator.close()
    atomic_write_csv(run.probe_dir / CSV, rows, COLUMNS)
    return rows
