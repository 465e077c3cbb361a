"""``choice``: the first route, arm or bearing an agent chooses in a test episode, against what a cognitive map and
a response habit predict (Tolman's detour, shortcut and cross-maze tests).

Per chosen checkpoint (default: the last) and per test condition, ``episodes`` seeded episodes (actions sampled
from π) are played until the choice is made, the episode ends or ``max_steps`` pass:

* **Detour-v0** (conditions ``block=A`` and ``block=B``): the first path (1, 2, 3) entered from the choice point
  after the agent met the block; a map predicts 2 under A and 3 under B, response learning 2 under both.
* **Shortcut-v0** (condition ``phase=test``): the first arm entered from the table, labelled by its compass
  bearing (``-90`` … ``+90``); a map predicts the arm nearest the goal's bearing (+60), response learning the
  trained route's first heading (+0).
* **CrossMaze-v0** (its held-out split, every goal): the first goal arm entered past the junction's curtains
  (:func:`tolman.probes.heatmap.first_arm`); a map (place learning) predicts the episode's goal arm.

The measure of each env is its :meth:`~tolman.mazes.classic.ClassicMazeEnv.choice_task` (the cross maze's comes
from its curtains). Files in ``RUN_DIR/probes/``:

* ``choice.csv`` (:data:`COLUMNS`), one row per episode: the choice (``none``: no choice was made), the first
  option entered at all, whether the block was met, the predictions and whether the choice matched them;
* ``choice_summary.csv`` (:data:`SUMMARY_COLUMNS`): per step, condition and option the count and share of the
  episodes that chose, with its exact (Clopper–Pearson) 95 % CI and the binomial p-value of "more often than
  chance" (one-sided); rows ``option=map`` and ``option=response`` are the shares that matched each prediction;
* ``choice.png``: the last checkpoint's choice shares with their CIs (chance dashed, the map's and the habit's
  predictions marked), beside the top-down map with each option labelled.

``tolman leaderboard`` reads ``choice.csv`` (its last checkpoint) as the run's map-consistent choice rate.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from tolman.agents.rundir.files import atomic_write_csv
from tolman.mazes.classic import ChoiceTask
from tolman.probes.defaults import CHOICE_CSV
from tolman.probes.heatmap import arm_axes, first_arm
from tolman.validation import positive_int

__all__ = ["COLUMNS", "CSV", "SUMMARY_COLUMNS", "ChoiceEpisode", "binomial_ci", "choice_conditions", "play_condition",
           "probe", "summarize"]

CSV = CHOICE_CSV
SUMMARY_CSV = "choice_summary.csv"
COLUMNS = ("step", "condition", "episode", "goal", "choice", "first_option", "armed", "map_choice",
           "response_choice", "map_consistent", "response_consistent", "steps", "success")
SUMMARY_COLUMNS = ("step", "condition", "option", "count", "n", "share", "ci_low", "ci_high", "chance",
                   "p_above_chance", "prediction")
#: Steps after which an episode without a choice is cut: a trained agent chooses within a few hundred.
MAX_STEPS = 3000
PIXELS_PER_CELL = 16

Act = Callable[[Any, bool, dict[str, Any]], int]


def binomial_ci(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper–Pearson) CI of a proportion ``k/n`` (``(nan, nan)`` for ``n = 0``)."""
    if n == 0:
        return float("nan"), float("nan")
    from scipy.stats import binomtest

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=level, method="exact")
    return float(ci.low), float(ci.high)


def p_above(k: int, n: int, p: float) -> float:
    """One-sided exact binomial p-value of ``k`` successes in ``n`` against a rate ``p`` (nan for ``n = 0``)."""
    if n == 0:
        return float("nan")
    from scipy.stats import binomtest

    return float(binomtest(int(k), int(n), p, alternative="greater").pvalue)


# ------------------------------------------------------------------------------------------------ the measure
@dataclass(frozen=True)
class Labeller:
    """One condition's measure: an env's :class:`ChoiceTask`, or the cross maze's curtained arms."""

    task: ChoiceTask | None
    arms: Any = None  # heatmap ArmAxis list (cross maze)

    @property
    def labels(self) -> list[str]:
        return self.task.labels if self.task is not None else [str(a.goal) for a in self.arms]

    def chance(self) -> float:
        return 1.0 / len(self.labels)

    def label(self, layout: Any, positions: np.ndarray, goal: int) -> tuple[str | None, str | None, bool, str | None,
                                                                          str | None]:
        """(choice, first option, armed, map prediction, response prediction) of a path of positions."""
        if self.task is not None:
            choice, first, armed = self.task.label_positions(layout, positions)
            return choice, first, armed, self.task.map_choice, self.task.response_choice
        arm = first_arm(positions, self.arms)
        label = None if arm is None else str(arm)
        return label, label, True, str(goal), None


def labeller_for(env: gym.Env) -> Labeller:
    """:raises ValueError: the env has no choice to measure (one line, naming the env)."""
    base = env.unwrapped
    if hasattr(base, "choice_task"):
        task = base.choice_task()
        if task is not None:
            return Labeller(task)
    axes = arm_axes(base.layout) if hasattr(base, "layout") else None
    if axes is not None:
        return Labeller(None, axes)
    name = env.spec.id if env.spec else type(base).__name__
    raise ValueError(f"choice: {name} has no choice point to measure (the probe covers Detour, Shortcut and the "
                     "cross maze; the latent maze's measure is info['blind_alley_entries'])")


def choice_conditions(env_id: str) -> list[tuple[str, dict[str, Any]]]:
    """``(name, kwargs over the run's held-out split)`` of each test condition: the env class's
    ``choice_conditions`` (Detour: blocks A and B), else the held-out split itself."""
    from tolman.registry import env_constructor

    conditions = getattr(env_constructor(env_id), "choice_conditions", ())
    if not conditions:
        return [("eval", {})]
    return [(",".join(f"{k}={v}" for k, v in c.items()), dict(c)) for c in conditions]


# ------------------------------------------------------------------------------------------------ playing
@dataclass
class ChoiceEpisode:
    """One played test episode, labelled."""

    condition: str
    episode: int
    goal: int
    choice: str | None
    first_option: str | None
    armed: bool
    map_choice: str | None
    response_choice: str | None
    steps: int
    success: bool

    def row(self, step: int) -> dict[str, Any]:
        def match(pred: str | None) -> Any:
            return "" if pred is None or self.choice is None else int(self.choice == pred)

        return {"step": step, "condition": self.condition, "episode": self.episode, "goal": self.goal,
                "choice": self.choice or "none", "first_option": self.first_option or "none",
                "armed": int(self.armed), "map_choice": self.map_choice or "", "response_choice":
                self.response_choice or "", "map_consistent": match(self.map_choice),
                "response_consistent": match(self.response_choice), "steps": self.steps, "success": int(self.success)}


def play_condition(env: gym.Env, act: Act, condition: str, episodes: int, seed: int,
                   max_steps: int = MAX_STEPS) -> list[ChoiceEpisode]:
    """Play ``episodes`` episodes (the env seeded once with ``seed``) until each makes its choice, ends or runs
    ``max_steps``; ``act(obs, episode_start, info)`` is the policy (a checkpoint's, or a scripted one in tests)."""
    labeller = labeller_for(env)
    layout = env.unwrapped.layout
    out = []
    for k in range(episodes):
        obs, info = env.reset(seed=seed) if k == 0 else env.reset()
        goal = int(info.get("goal_index", 0))
        positions = [np.asarray(info["agent_pos"], dtype=np.float64)]
        cell = layout.world_to_cell(*positions[-1])
        labelled = labeller.label(layout, np.array(positions), goal)
        t, done = 0, False
        while t < max_steps and not done and labelled[0] is None:
            obs, _, terminated, truncated, info = env.step(act(obs, t == 0, info))
            t += 1
            done = terminated or truncated
            positions.append(np.asarray(info["agent_pos"], dtype=np.float64))
            now = layout.world_to_cell(*positions[-1])
            if now != cell or done:
                cell = now
                labelled = labeller.label(layout, np.array(positions), goal)
        choice, first, armed, pred_map, pred_resp = labelled
        out.append(ChoiceEpisode(condition, k, goal, choice, first, armed, pred_map, pred_resp, t,
                                 bool(info.get("is_success", False))))
    return out


def _actor(agent: Any, env: gym.Env, seed: int) -> Act:
    from tolman.probes.loader import ExternalAgent
    from tolman.probes.trajectory import ExternalStepper, PolicyStepper

    stepper = ExternalStepper(agent, env, seed) if isinstance(agent, ExternalAgent) else PolicyStepper(agent, seed)
    return stepper.act


# ------------------------------------------------------------------------------------------------ statistics
def summarize(rows: Sequence[dict[str, Any]], labels: dict[str, list[str]], chance: dict[str, float]
              ) -> list[dict[str, Any]]:
    """:data:`SUMMARY_COLUMNS` rows from :data:`COLUMNS` rows; ``labels``/``chance`` per condition."""
    out = []
    for step in sorted({int(r["step"]) for r in rows}):
        for condition in dict.fromkeys(r["condition"] for r in rows if int(r["step"]) == step):
            mine = [r for r in rows if int(r["step"]) == step and r["condition"] == condition]
            chose = [r for r in mine if r["choice"] != "none"]
            n, p0 = len(chose), chance[condition]
            preds = {"map": {r["map_choice"] for r in chose} - {""}, "response": {r["response_choice"] for r in chose}
                     - {""}}
            entries = [(opt, sum(r["choice"] == opt for r in chose), "") for opt in labels[condition]]
            entries.append(("none", len(mine) - n, ""))
            for kind in ("map", "response"):
                hits = [r[f"{kind}_consistent"] for r in chose if r[f"{kind}_consistent"] != ""]
                if hits:
                    entries.append((kind, sum(int(h) for h in hits), "/".join(sorted(preds[kind]))))
            for option, count, prediction in entries:
                total = len(mine) if option == "none" else n
                low, high = binomial_ci(count, total)
                out.append({"step": step, "condition": condition, "option": option, "count": count, "n": total,
                            "share": _round(count / total if total else float("nan")), "ci_low": _round(low),
                            "ci_high": _round(high), "chance": "" if option == "none" else _round(p0),
                            "p_above_chance": "" if option == "none" else _round(p_above(count, total, p0)),
                            "prediction": prediction})
    return out


def _round(x: float) -> Any:
    return "" if not np.isfinite(x) else round(float(x), 6)


# ------------------------------------------------------------------------------------------------ the probe
def probe(run: Any, steps: Sequence[int], *, episodes: int = 20, seed: int = 0, max_steps: int = MAX_STEPS,
          progress: bool = True) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Play, label and write (see the module docstring); returns ``(choice.csv rows, choice_summary.csv rows)``.

    :raises ValueError: the run's env has no choice point (before anything is written).
    """
    positive_int("--episodes", episodes)
    positive_int("--max-steps", max_steps)
    env_id = run.env_spec("eval")[0]
    conditions = choice_conditions(env_id)
    envs = {name: run.make_env("eval", **kw) for name, kw in conditions}
    try:
        labellers = {name: labeller_for(env) for name, env in envs.items()}
        rows: list[dict[str, Any]] = []
        for agent in run.iter_load(steps, "choice", progress):
            for name, env in envs.items():
                played = play_condition(env, _actor(agent, env, seed), name, episodes, seed, max_steps)
                rows += [e.row(agent.step) for e in played]
        labels = {name: lab.labels for name, lab in labellers.items()}
        summary = summarize(rows, labels, {name: lab.chance() for name, lab in labellers.items()})
        atomic_write_csv(run.probe_dir / CSV, rows, COLUMNS)
        atomic_write_csv(run.probe_dir / SUMMARY_CSV, summary, SUMMARY_COLUMNS)
        from tolman.probes.plots import plot_choice

        plot_choice(run.probe_dir / "choice.png", summary, envs, labellers, f"{run.label}: first choice")
    finally:
        for env in envs.values():
            env.close()
    return rows, summary


def probe_rows(run: Any, checkpoints: str = "last", *, progress: bool = True) -> list[dict[str, Any]]:
    """``tolman probe choice RUN_DIR --checkpoints CHECKPOINTS`` with its defaults (what ``tolman sweep``'s
    ``probes: [choice]`` runs after each trial): the ``choice.csv`` rows, written with the summary and the plot."""
    from tolman.probes.loader import as_run

    run = as_run(run)
    rows, _ = probe(run, run.select(checkpoints), progress=progress)
    return rows


def option_anchors(env: gym.Env, labeller: Labeller) -> dict[str, tuple[float, float]]:
    """World point at which to write each option's label on the map: its cells' centroid (the cross maze: its
    goal)."""
    base = env.unwrapped
    if labeller.task is None:
        return {str(a.goal): base.layout.goal_center(a.goal) for a in labeller.arms}
    out = {}
    for label, cells in labeller.task.options.items():
        pts = np.array([base.layout.cell_center(r, c) for r, c in sorted(cells)])
        far = pts[np.argmax(np.linalg.norm(pts - np.array(base.layout.cell_center(*sorted(labeller.task.hub)[0])),
                                           axis=1))] if len(pts) > 1 else pts[0]
        out[label] = (float(far[0]), float(far[1]))
    return out


def plot_comparison(path: Path, results: Sequence[tuple[Any, Sequence[dict[str, Any]]]]) -> Path:
    """Each run's map-consistent share per condition at its last checkpoint, with exact 95 % CIs."""
    from tolman.probes.plots import panel_title, plt, save_figure

    fig, ax = plt.subplots(figsize=(max(4.0, 1.2 * len(results) + 2), 3.6))
    x = 0
    ticks, names = [], []
    for run, summary in results:
        last = max(int(r["step"]) for r in summary)
        for r in summary:
            if int(r["step"]) == last and r["option"] == "map" and r["share"] != "":
                share = float(r["share"])
                ax.errorbar([x], [share], yerr=[[share - float(r["ci_low"])], [float(r["ci_high"]) - share]],
                            fmt="o", capsize=3)
                ax.plot([x - 0.3, x + 0.3], [float(r["chance"])] * 2, color="0.4", linestyle=":")
                ticks.append(x)
                names.append(f"{panel_title(run.name, 24)}\n{r['condition']}")
                x += 1
    ax.set_xticks(ticks, names, fontsize=6)
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("map-consistent first choice")
    ax.set_title("map-consistent choice (dotted: chance)", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)
