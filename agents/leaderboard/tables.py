"""``tolman leaderboard``'s tables: raw per-run rows first (``runs.csv``, ``curves.csv``), then the aggregates
(``leaderboard.csv``, ``improvement.csv``), which are computed from ``runs.csv``'s rows alone.

* ``runs.csv``: one row per RUN_DIR (:data:`RUN_COLUMNS`): what ran (env, kwargs, schedule with its resolved and
  actual transition steps, seed, budget, recipe, code version), its status, the final held-out evaluation of its
  primary goal group (the held-out goal where there is one, else every episode), the area under its held-out
  success curve, its sharpness when probed, its map-consistent choice rate when ``tolman probe choice`` ran
  (``map_choice_rate`` over ``map_choice_n`` test choices; pooled over seeds as IQM with CIs in leaderboard.csv
  like every metric), its wall time (``wall_s``, the sum of its sessions) and, last, the exact (Clopper–Pearson)
  95 % intervals of its final ``success_rate`` and ``success_tight`` over ``n_episodes`` (:data:`CP_COLUMNS`).
* ``leaderboard.csv``, long format, one row per (env, kwargs, split, recipe, schedule, metric)
  (:data:`BOARD_COLUMNS`): IQM with its 95 % stratified-bootstrap CI, the mean, the complete runs it pools and the
  incomplete runs it left out.
* ``improvement.csv``: the probability that a run of each S2D variant beats a run of each other schedule (for
  episode lengths: is shorter), with its CI (:data:`POI_COLUMNS`).

Pooling is refused, not guessed: complete runs of one env, kwargs and recipe at different budgets, from different
code versions, or of one budget that trained different numbers of steps (``num_timesteps``: a run resumed from a
checkpoint off the rollout grid), are an error unless ``pool_budgets`` / ``pool_versions`` / ``pool_trained_steps``
say otherwise.
"""

from __future__ import annotations

import datetime as dt
import json
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tolman.agents.leaderboard.copies import COPY_COLUMNS, flag_copies
from tolman.agents.leaderboard.latent import LATENT_COLUMNS, latent_columns
from tolman.agents.leaderboard.stats import DEFAULT_REPS, iqm_estimates, poi_estimates
from tolman.agents.rundir.files import read_csv
from tolman.agents.rundir.git_state import tree_id
from tolman.agents.rundir.results import EVAL_METRICS, RunResults, find_run_dirs, read_run, to_float
from tolman.registry import variant_kwargs as registry_variant_kwargs
from tolman.schedules import is_sparse_to_dense

__all__ = ["BOARD_COLUMNS", "CP_COLUMNS", "CURVE_COLUMNS", "FINAL_EVAL_COLUMNS", "GOAL_USE_COLUMNS", "METRICS",
           "POI_COLUMNS",
           "RUN_COLUMNS", "Board", "build_board", "cell_key", "clopper_pearson", "code_version", "collect",
           "final_eval_columns", "goal_use_columns", "is_s2d", "run_row",
           "schedule_order", "variant_kwargs"]

#: Exact (Clopper–Pearson) 95 % intervals of a run's final success rates (:func:`clopper_pearson`); appended last,
#: so every earlier column of runs.csv reads as before.
CP_COLUMNS = ("success_rate_ci_low", "success_rate_ci_high", "success_tight_ci_low", "success_tight_ci_high")
#: Metric -> direction: +1 higher is better, -1 lower is better, 0 no direction (no probability of improvement).
METRICS: dict[str, int] = {"success_rate": 1, "success_tight": 1, "success_auc": 1, "episode_length": -1,
                           "episode_length_median": -1, "return": 1, "sharpness": 0, "map_choice_rate": 1,
                           "final_eval_success": 1, "goal_use": 1, "goal_use_value_gap": 1,
                           "errors_after_onset": -1, "errors_final": -1}
#: ``tolman probe final-eval``'s figure of the run (:func:`final_eval_columns`): its success within the cap over
#: ``final_eval_n`` episodes of its primary goal group at its final step, with the exact 95 % interval; appended
#: after :data:`CP_COLUMNS`, so every earlier column of runs.csv reads as before. The latent maze's error figures
#: (:mod:`~tolman.agents.leaderboard.latent`, ``LATENT_COLUMNS``) come after goal use's.
FINAL_EVAL_COLUMNS = ("final_eval_success", "final_eval_n", "final_eval_limit", "final_eval_ci_low",
                      "final_eval_ci_high")
#: ``tolman probe goal-use``'s figure of the run (:func:`goal_use_columns`, the object rooms): ``goal_use`` at the
#: final checkpoint and the touches of its true-goal pass, then (appended later) its critic's ``value_gap``;
#: appended last.
GOAL_USE_COLUMNS = ("goal_use", "goal_use_n_touched", "goal_use_value_gap")
_RUN_METRICS = tuple(m for m in METRICS if m not in FINAL_EVAL_COLUMNS + GOAL_USE_COLUMNS + LATENT_COLUMNS)
RUN_COLUMNS = ("run", "run_dir", "status", "env", "kwargs", "split", "recipe", "schedule", "stages", "switch_steps",
               "switched_at", "seed", "steps", "num_timesteps", "max_episode_steps", "eval_protocol", "final_step",
               "n_episodes",
               "n_unfinished", *_RUN_METRICS, "map_choice_n", "wall_s", "code_version", "git_sha", "git_dirty",
               "tolman_version",
               *COPY_COLUMNS, *CP_COLUMNS, *FINAL_EVAL_COLUMNS, *GOAL_USE_COLUMNS, *LATENT_COLUMNS)
BOARD_COLUMNS = ("env", "kwargs", "split", "recipe", "schedule", "steps", "n_runs", "n_incomplete", "metric", "iqm",
                 "mean", "ci_low", "ci_high")
POI_COLUMNS = ("env", "kwargs", "split", "recipe", "steps", "metric", "method", "baseline", "n_method", "n_baseline",
               "probability", "ci_low", "ci_high")
CURVE_COLUMNS = ("run", "status", "env", "kwargs", "split", "recipe", "schedule", "seed", "steps", "switch_steps",
                 "step", *EVAL_METRICS)


def schedule_order(schedule: str) -> tuple[int, str]:
    """Sort key: the built-in schedules in their documented order, then any other spec alphabetically."""
    from tolman.schedules import BUILTIN_SCHEDULES

    return (BUILTIN_SCHEDULES.index(schedule), "") if schedule in BUILTIN_SCHEDULES else (len(BUILTIN_SCHEDULES),
                                                                                          schedule)


def is_s2d(row: Mapping[str, Any]) -> bool:
    """Whether a ``runs.csv`` row is an S2D run, from the stages its manifest stored (``stages`` column;
    :func:`tolman.schedules.is_sparse_to_dense`), never from the spec's spelling.

    :raises ValueError: a runs.csv written before the ``stages`` column.
    """
    if "stages" not in row:
        raise ValueError(f"runs.csv row {row.get('run')!r} has no 'stages' column (written by an older tolman); "
                         "regenerate it from the RUN_DIRs: tolman leaderboard RUN_DIR ...")
    return is_sparse_to_dense([s for s in str(row["stages"] or "").split(">") if s])


def _stages(manifest: Mapping[str, Any]) -> str:
    """The run's reward stages as its manifest stored them (``sparse>dense``); empty for a manifest without."""
    stored = manifest.get("schedule")
    stages = stored.get("stages") if isinstance(stored, Mapping) else None
    return ">".join(str(s) for s in stages) if isinstance(stages, list | tuple) else ""


def _dumps(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def variant_kwargs(manifest: Mapping[str, Any]) -> dict[str, Any]:
    """The env kwargs that make this run's env differ from its recipe's: everything the training envs got, less
    the recipe's own ``env_kwargs`` and ``shaping_gamma`` where it is the learner's γ (always, unless overridden),
    resolved against the env's defaults (:func:`tolman.registry.variant_kwargs`: a cross-maze run that names no
    ``held_out_goal`` and one that names 2 are one cell)."""
    env = manifest.get("env", {}) or {}
    kwargs = dict(env.get("kwargs", {}))
    recipe = manifest.get("recipe", {}) or {}
    for key, value in (recipe.get("env_kwargs") or {}).items():
        if kwargs.get(key) == value:
            kwargs.pop(key)
    if "shaping_gamma" in kwargs and kwargs["shaping_gamma"] == (recipe.get("hyperparams") or {}).get("gamma"):
        kwargs.pop("shaping_gamma")
    env_id = env.get("id") or (manifest.get("config") or {}).get("env_id")
    return registry_variant_kwargs(str(env_id), kwargs) if env_id else kwargs


def _one_code_version(git: Mapping[str, Any], versions: Mapping[str, Any]) -> str:
    sha = git.get("sha")
    if sha:
        tree = tree_id(str(sha))
        base = f"tree:{tree}" if tree else f"commit:{str(sha)[:12]}"
    else:
        base = f"tolman-{versions.get('tolman')}"
    return base + ("+dirty" if git.get("dirty") else "")


def code_version(manifest: Mapping[str, Any]) -> str:
    """``tree:<id>`` (the git trees of :data:`~tolman.agents.rundir.git_state.CODE_PATHS` at the run's commit, so
    commits
    that only add results keep the version), ``commit:<sha>`` when that commit is not in this checkout,
    ``tolman-<version>`` outside git; ``+dirty`` when the run's code had uncommitted changes. A run resumed under
    other code lists each session's version in order, joined by ``>`` (so it is not pooled with single-version
    runs without ``--pool-versions``). Sessions written before sessions kept their own ``git`` count as the
    top-level one."""
    top_git, top_versions = manifest.get("git") or {}, manifest.get("versions") or {}
    seen: list[str] = []
    for session in manifest.get("sessions") or [{}]:
        version = _one_code_version(session.get("git") or top_git, session.get("versions") or top_versions)
        if version not in seen:
            seen.append(version)
    return ">".join(seen)


#: The fields of a manifest's ``evaluation`` that make two runs' figures comparable (the rest follow from them).
PROTOCOL_FIELDS = ("episodes", "max_episode_steps", "episode_limit", "tight_limit", "deterministic")


def eval_protocol(manifest: Mapping[str, Any]) -> str:
    """The run's evaluation protocol as one ``runs.csv`` cell, ``episodes=12;max_episode_steps=20000;...``; empty
    for a manifest without one. Trained and ``tolman evaluate`` runs record the same block."""
    protocol = manifest.get("evaluation")
    if not isinstance(protocol, Mapping):
        return ""
    return ";".join(f"{k}={protocol.get(k)}" for k in PROTOCOL_FIELDS)


def _switched_at(manifest: Mapping[str, Any]) -> str:
    """Per later stage, the first and last env's actual switch step: ``"205-260"`` (stages joined by ``;``)."""
    steps: dict[int, list[int]] = defaultdict(list)
    for entry in manifest.get("stage_switches") or []:
        if isinstance(entry, Mapping) and entry.get("stage") and entry.get("step") is not None:
            steps[int(entry["stage"])].append(int(entry["step"]))
    return ";".join(f"{min(v)}-{max(v)}" for _, v in sorted(steps.items()))


def _wall_s(manifest: Mapping[str, Any]) -> float | None:
    """Seconds the run spent in its sessions (each ``updated_at - started_at``); a one-session manifest from
    before sessions kept ``updated_at`` uses the run's own ``updated_at``. None when a session's end is unknown."""
    sessions = manifest.get("sessions") or []
    total = 0.0
    for i, session in enumerate(sessions):
        end = session.get("updated_at") or (manifest.get("updated_at") if i == len(sessions) - 1 else None)
        if not end or not session.get("started_at"):
            return None
        total += (dt.datetime.fromisoformat(end) - dt.datetime.fromisoformat(session["started_at"])).total_seconds()
    return round(total, 1) if sessions else None


def _auc(results: RunResults) -> float | None:
    """Area under the held-out success curve over the evaluated steps, divided by their span (mean success)."""
    steps = np.asarray(results.curve.steps, dtype=float)
    values = results.curve.values.get("success_rate", ())
    pairs = [(s, v) for s, v in zip(steps, values, strict=True) if v is not None]
    if len(pairs) < 2 or pairs[-1][0] <= pairs[0][0]:
        return None
    s, v = np.asarray(pairs).T
    return float(np.sum((v[1:] + v[:-1]) / 2 * np.diff(s)) / (s[-1] - s[0]))


def _map_choice(run_dir: Path) -> dict[str, Any]:
    """``map_choice_rate`` and ``map_choice_n`` from ``probes/choice.csv`` (``tolman probe choice``): the share of
    the last probed checkpoint's test choices that matched a cognitive map's prediction; empty without the file."""
    # Read here, not through tolman.probes (which imports torch): the leaderboard is a layer below the probes.
    path = Path(run_dir) / "probes" / "choice.csv"
    rows = read_csv(path) if path.is_file() else []
    steps = [int(r["step"]) for r in rows if str(r.get("step") or "").strip()]
    hits = [int(r["map_consistent"]) for r in rows if steps and str(r.get("step") or "").strip()
            and int(r["step"]) == max(steps) and str(r.get("map_consistent") or "").strip()]
    if not hits:
        return {"map_choice_rate": None, "map_choice_n": None}
    return {"map_choice_rate": round(float(np.mean(hits)), 6), "map_choice_n": len(hits)}


def final_eval_columns(results: RunResults) -> dict[str, Any]:
    """:data:`FINAL_EVAL_COLUMNS` from ``probes/final_eval.csv`` (``tolman probe final-eval``): its row of the run's
    primary goal group at the run's final evaluation step; empty without one. A final evaluation of an earlier
    checkpoint is not the run's final figure, so it is not read as one."""
    # The file's name is spelled here, not imported from tolman.probes (torch): the leaderboard is a layer below.
    row = _probe_row_at_final_step(results, "final_eval.csv", lambda r: r.get("goal") == results.goal)
    if row is None:
        return dict.fromkeys(FINAL_EVAL_COLUMNS)
    n, limit = to_float(row.get("n_episodes")), to_float(row.get("episode_limit"))
    return {"final_eval_success": to_float(row.get("success_rate")), "final_eval_n": None if n is None else int(n),
            "final_eval_limit": None if limit is None else int(limit),
            "final_eval_ci_low": to_float(row.get("success_ci_low")),
            "final_eval_ci_high": to_float(row.get("success_ci_high"))}


def goal_use_columns(results: RunResults) -> dict[str, Any]:
    """:data:`GOAL_USE_COLUMNS` from ``probes/goal_use.csv`` (``tolman probe goal-use``): the true-goal pass's row at
    the run's final step; empty without one (an earlier checkpoint's figure is not the run's)."""
    row = _probe_row_at_final_step(results, "goal_use.csv", lambda r: to_float(r.get("goal_shift")) == 0)
    if row is None:
        return dict.fromkeys(GOAL_USE_COLUMNS)
    touched = to_float(row.get("n_touched"))
    return {"goal_use": to_float(row.get("goal_use")), "goal_use_n_touched": None if touched is None else int(touched),
            "goal_use_value_gap": to_float(row.get("value_gap"))}


def _probe_row_at_final_step(results: RunResults, name: str, keep: Callable[[dict[str, str]], bool]
                             ) -> dict[str, str] | None:
    """The last row of ``probes/NAME`` at the run's final step that ``keep`` accepts; None without one (a probe of
    an earlier checkpoint is not the run's figure)."""
    if results.final_step is None:
        return None
    mine = [r for r in read_csv(Path(results.run_dir) / "probes" / name)
            if keep(r) and to_float(r.get("step")) == results.final_step]
    return mine[-1] if mine else None


def clopper_pearson(rate: float | None, n: int | None) -> tuple[float | None, float | None]:
    """The exact binomial (Clopper–Pearson) 95 % interval of a success rate observed over ``n`` episodes
    (``scipy.stats.binomtest(k, n).proportion_ci(method="exact")``, ``k = rate · n``); ``(None, None)`` without a
    rate or episodes, or when ``rate · n`` is not a whole number of successes (a rate not over those episodes)."""
    if rate is None or not n:
        return None, None
    k = rate * n
    if abs(k - round(k)) > 1e-6 * n or not 0 <= round(k) <= n:
        return None, None
    from scipy.stats import binomtest

    ci = binomtest(int(round(k)), int(n)).proportion_ci(confidence_level=0.95, method="exact")
    return round(float(ci.low), 6), round(float(ci.high), 6)


def _cp_columns(results: RunResults) -> dict[str, float | None]:
    out: dict[str, float | None] = {}
    for metric in ("success_rate", "success_tight"):
        out[f"{metric}_ci_low"], out[f"{metric}_ci_high"] = clopper_pearson(results.final.get(metric),
                                                                            results.n_episodes)
    return out


def run_row(results: RunResults) -> dict[str, Any]:
    """The ``runs.csv`` row of one run (see :data:`RUN_COLUMNS`)."""
    m = results.manifest
    config = m.get("config", {})
    git = m.get("git") or {}
    split = results.split or (m.get("eval_env") or {}).get("split")
    row: dict[str, Any] = {
        "run": m.get("run_name", results.run_dir.name), "run_dir": str(results.run_dir), "status": results.status,
        "env": (m.get("env") or {}).get("id", config.get("env_id")), "kwargs": _dumps(variant_kwargs(m)),
        "split": f"{split}/{results.goal}" if results.goal else (split or ""),
        "recipe": config.get("recipe"), "schedule": config.get("schedule"), "stages": _stages(m),
        "switch_steps": ";".join(str(t) for t in (m.get("schedule") or {}).get("switch_steps", [])),
        "switched_at": _switched_at(m), "seed": m.get("seed", config.get("seed")),
        "steps": m.get("steps", config.get("steps")), "num_timesteps": m.get("num_timesteps"),
        "max_episode_steps": (m.get("env") or {}).get("max_episode_steps"), "eval_protocol": eval_protocol(m),
        "final_step": results.final_step,
        "n_episodes": results.n_episodes, "n_unfinished": results.n_unfinished,
        **{k: results.final.get(k) for k in EVAL_METRICS},
        "success_auc": _auc(results), "sharpness": results.sharpness, **_map_choice(results.run_dir),
        "wall_s": _wall_s(m),
        "code_version": code_version(m), "git_sha": git.get("sha"), "git_dirty": git.get("dirty"),
        "tolman_version": (m.get("versions") or {}).get("tolman"), **_cp_columns(results),
        **final_eval_columns(results), **goal_use_columns(results), **latent_columns(results.run_dir, m),
    }
    return row


def _curve_rows(results: RunResults, row: Mapping[str, Any]) -> list[dict[str, Any]]:
    keep = ("run", "status", "env", "kwargs", "split", "recipe", "schedule", "seed", "steps", "switch_steps")
    head = {k: row[k] for k in keep}
    return [{**head, "step": step, **{m: v[i] for m, v in results.curve.values.items()}}
            for i, step in enumerate(results.curve.steps)]


def collect(paths: Sequence[Path], goal: str | None = None) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """``(runs.csv rows, curves.csv rows)`` of every RUN_DIR under ``paths``, each judged on the goal group
    ``goal`` (default: the held-out goal where eval.csv has one, else every episode).

    :raises ValueError: a path that does not exist, no RUN_DIR under them, or a run without ``goal``.
    """
    run_dirs = find_run_dirs(paths)
    if not run_dirs:
        raise ValueError(f"no RUN_DIRs (folders with manifest.json) under {', '.join(map(str, paths))}")
    runs, curves, manifests = [], [], []
    for run_dir in run_dirs:
        results = read_run(run_dir, goal)
        row = run_row(results)
        runs.append(row)
        manifests.append(results.manifest)
        curves.extend(_curve_rows(results, row))
    flag_copies(runs, manifests)
    return runs, curves


# --------------------------------------------------------------------------------------------------- aggregates


def cell_key(row: Mapping[str, Any]) -> tuple[str, str, str, str]:
    """What one comparison pools over: ``(env, kwargs, split, recipe)``."""
    return str(row["env"]), str(row["kwargs"]), str(row["split"]), str(row["recipe"])


@dataclass
class Board:
    """The aggregates: ``rows`` (leaderboard.csv), ``poi`` (improvement.csv), and what was left out."""

    rows: list[dict[str, Any]]
    poi: list[dict[str, Any]]
    n_runs: int
    n_complete: int
    incomplete: dict[str, int]


def _check_pooling(complete: Sequence[Mapping[str, Any]], pool_budgets: bool, pool_versions: bool,
                   pool_trained_steps: bool = False) -> None:
    _check_protocols(complete)
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for row in complete:
        groups[(str(row["env"]), str(row["kwargs"]), str(row["recipe"]))].append(row)
    for (env, kwargs, recipe), rows in groups.items():
        where = f"{env} {kwargs} (recipe {recipe})"
        for column, allowed, flag, what in (("steps", pool_budgets, "--pool-budgets", "budgets"),
                                            ("code_version", pool_versions, "--pool-versions", "code versions")):
            counts: dict[str, int] = defaultdict(int)
            for row in rows:
                counts[str(row[column])] += 1
            if len(counts) > 1 and not allowed:
                listed = ", ".join(f"{v} ({n} runs)" for v, n in sorted(counts.items()))
                raise ValueError(f"conflicting {what} in {where}: {column} {listed}; pass {flag} to pool them, "
                                 "or give the directories of one")
        if not pool_trained_steps:
            _check_trained_steps(rows, where)


def _check_protocols(complete: Sequence[Mapping[str, Any]]) -> None:
    """Every run shown for one env, kwargs and split, whatever its recipe or trainer (``tolman evaluate`` runs
    included), was evaluated under one protocol: other episode counts or limits make figures that do not compare,
    so they are refused, with no flag to pool them."""
    groups: dict[tuple[str, str, str], dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    for row in complete:
        if row.get("eval_protocol"):  # a runs.csv from before the column: nothing to check
            key = (str(row["env"]), str(row["kwargs"]), str(row["split"]))
            groups[key][str(row["eval_protocol"])].append(str(row["run"]))
    for (env, kwargs, split), protocols in sorted(groups.items()):
        if len(protocols) > 1:
            listed = "; ".join(f"{p} ({len(runs)} runs, e.g. {runs[0]})" for p, runs in sorted(protocols.items()))
            raise ValueError(f"{env} {kwargs} {split}: runs evaluated under different protocols do not compare: "
                             f"{listed}; evaluate them alike (tolman evaluate --episodes) or give the directories "
                             "of one")


def _check_trained_steps(rows: Sequence[Mapping[str, Any]], where: str) -> None:
    """Runs asked for one budget must have trained one number of steps (``num_timesteps``): the trainer ends every
    run at the first rollout boundary >= ``steps``, so a difference is a run resumed off the rollout grid (before
    the trainer kept checkpoints on it) or another ``n_envs``. Different budgets are ``--pool-budgets``'s matter."""
    by_budget: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for row in rows:
        by_budget[str(row["steps"])][str(row.get("num_timesteps") or "")] += 1
    for steps, counts in sorted(by_budget.items()):
        if len(counts) > 1:
            listed = ", ".join(f"{v or '?'} ({n} runs)" for v, n in sorted(counts.items()))
            raise ValueError(f"conflicting trained steps in {where}: steps {steps} trained num_timesteps {listed}; "
                             "pass --pool-trained-steps to pool them, or give the directories of one")


def _value(row: Mapping[str, Any], metric: str) -> float | None:
    return to_float(row.get(metric))


def build_board(runs: Iterable[Mapping[str, Any]], *, pool_budgets: bool = False, pool_versions: bool = False,
                pool_trained_steps: bool = False, reps: int = DEFAULT_REPS, seed: int = 0) -> Board:
    """Aggregate ``runs.csv`` rows (complete runs only; the others are counted per cell).

    :raises ValueError: no complete run, or pooling :func:`_check_pooling` refuses.
    """
    runs = list(runs)
    complete = [r for r in runs if r.get("status") == "complete"]
    if not complete:
        statuses = defaultdict(int)
        for r in runs:
            statuses[str(r.get("status"))] += 1
        listed = ", ".join(f"{n} {s}" for s, n in sorted(statuses.items()))
        raise ValueError(f"no complete runs among the {len(runs)} found ({listed})")
    _check_pooling(complete, pool_budgets, pool_versions, pool_trained_steps)
    incomplete: dict[tuple[str, str, str, str], int] = defaultdict(int)
    for r in runs:
        if r.get("status") != "complete":
            incomplete[(str(r["env"]), str(r["kwargs"]), str(r["recipe"]), str(r["schedule"]))] += 1
    cells: dict[tuple[tuple[str, str, str, str], str], list[Mapping[str, Any]]] = defaultdict(list)
    for r in complete:
        cells[(cell_key(r), str(r["schedule"]))].append(r)

    def steps_of(rows: Sequence[Mapping[str, Any]]) -> str:
        values = {str(r["steps"]) for r in rows}
        return values.pop() if len(values) == 1 else "mixed"

    # One list of samples for every (cell, schedule, metric), estimated in one stacked bootstrap.
    wanted: list[tuple[tuple[str, str, str, str], str, str, list[float]]] = []
    for (key, schedule), rows in sorted(cells.items(), key=lambda c: (c[0][0], schedule_order(c[0][1]))):
        for metric in METRICS:
            values = [v for v in (_value(r, metric) for r in rows) if v is not None]
            if values:
                wanted.append((key, schedule, metric, values))
    estimates = iqm_estimates([w[3] for w in wanted], reps=reps, seed=seed)
    board: list[dict[str, Any]] = []
    for (key, schedule, metric, values), est in zip(wanted, estimates, strict=True):
        env, kwargs, split, recipe = key
        board.append({"env": env, "kwargs": kwargs, "split": split, "recipe": recipe, "schedule": schedule,
                      "steps": steps_of(cells[(key, schedule)]), "n_runs": len(values),
                      "n_incomplete": incomplete.get((env, kwargs, recipe, schedule), 0), "metric": metric,
                      "iqm": round(est.value, 6), "mean": round(float(np.mean(values)), 6),
                      "ci_low": round(est.low, 6), "ci_high": round(est.high, 6)})
    # Cells with incomplete runs only still get a row, so that nothing goes missing silently.
    present = {(k[0], k[1], k[3], s) for k, s in cells}
    splits = {(k[0], k[1], k[3]): k[2] for k, _ in cells}
    for (env, kwargs, recipe, schedule), n in sorted(incomplete.items()):
        if (env, kwargs, recipe, schedule) not in present:
            board.append({"env": env, "kwargs": kwargs, "split": splits.get((env, kwargs, recipe), ""),
                          "recipe": recipe, "schedule": schedule, "steps": "", "n_runs": 0, "n_incomplete": n,
                          "metric": "success_rate", "iqm": None, "mean": None, "ci_low": None, "ci_high": None})
    return Board(board, _improvement(cells, reps, seed), len(runs), len(complete),
                 {"/".join(k): n for k, n in incomplete.items()})


def _improvement(cells: Mapping[tuple[tuple[str, str, str, str], str], Sequence[Mapping[str, Any]]], reps: int,
                 seed: int) -> list[dict[str, Any]]:
    by_key: dict[tuple[str, str, str, str], dict[str, Sequence[Mapping[str, Any]]]] = defaultdict(dict)
    for (key, schedule), rows in cells.items():
        by_key[key][schedule] = rows
    wanted = []
    for key, schedules in sorted(by_key.items()):
        for metric, direction in METRICS.items():
            if direction == 0:
                continue
            values = {s: [direction * v for v in (_value(r, metric) for r in rows) if v is not None]
                      for s, rows in schedules.items()}
            s2d = {s: all(is_s2d(r) for r in rows) for s, rows in schedules.items()}
            for method in sorted((s for s in values if s2d[s] and values[s]), key=schedule_order):
                for baseline in sorted((s for s in values if not s2d[s] and values[s]), key=schedule_order):
                    wanted.append((key, metric, method, baseline, values[method], values[baseline]))
    estimates = poi_estimates([(w[4], w[5]) for w in wanted], reps=reps, seed=seed + 1)
    rows_out = []
    for (key, metric, method, baseline, x, y), est in zip(wanted, estimates, strict=True):
        env, kwargs, split, recipe = key
        steps = {str(r["steps"]) for s in (method, baseline) for r in by_key[key][s]}
        rows_out.append({"env": env, "kwargs": kwargs, "split": split, "recipe": recipe,
                         "steps": steps.pop() if len(steps) == 1 else "mixed", "metric": metric, "method": method,
                         "baseline": baseline, "n_method": len(x), "n_baseline": len(y),
                         "probability": round(est.value, 6), "ci_low": round(est.low, 6),
                         "ci_high": round(est.high, 6)})
    return rows_out
