"""``tolman bench probes``: the speed goal of ``rnn-distance``, against the step-by-step path it replaces.

Goal (issue 9): ``rnn-distance`` over 20 checkpoints of a 3000-step trajectory in ≤ 60 s on 2 cores.

The bench builds a RUN_DIR of ``--checkpoints`` checkpoints of the ``default`` recipe's CrossMaze network at its
observation size (57×32; the checkpoints are the initial network with seeded noise added, so they differ like
training checkpoints and load like them), plays one episode of ``--steps`` steps with random actions (the
limit raised through ``max_episode_steps``, the paper's 2000–3000-step episodes), and times
:func:`tolman.probes.rnn_distance.rnn_distance_rows` end to end: every checkpoint loaded from its zip, the CNN run
once over the trajectory, the LSTM once, the cell states recovered, the mean pairwise distance of 3000 states.

Baseline in the same run: the same replay by ``model.predict`` one step at a time (what the paper's code does
through its hooks), timed on ``--baseline-checkpoints`` checkpoints and scaled to all of them.

``fast_cpu_s`` is the CPU time of the timed part (one torch thread, so on an idle machine it is the wall time):
on a shared machine it tells the probe's own cost apart from waiting for the cores.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

__all__ = ["ProbeSpeed", "add_bench_probes_parser", "measure_rnn_distance_speed"]

ENV_ID = "Tolman/CrossMaze-v0"
GOAL_S = 60.0


@dataclass
class ProbeSpeed:
    checkpoints: int
    trajectory_steps: int
    obs: str
    lstm_hidden: int
    torch_threads: int
    fast_s: float
    fast_cpu_s: float
    fast_per_checkpoint_s: float
    predict_per_checkpoint_s: float
    predict_estimated_s: float
    speedup: float
    goal_s: float
    met: bool


def _make_run(root: Path, n_checkpoints: int, steps: int, seed: int) -> tuple[Path, int]:
    """A RUN_DIR with ``n_checkpoints`` checkpoints of the default maze network and a manifest."""
    import gymnasium as gym
    import torch
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from tolman.agents.rundir.checkpoints import save_checkpoint
    from tolman.agents.rundir.files import atomic_write_json
    from tolman.agents.train.recipes import load_recipe

    recipe = load_recipe("default", ENV_ID)
    kwargs = {**recipe.env_kwargs, "max_episode_steps": steps}
    venv = DummyVecEnv([lambda: gym.make(ENV_ID, **kwargs)])
    try:
        model = RecurrentPPO(recipe.policy, venv, seed=seed, device="cpu",
                             policy_kwargs=recipe.resolved_policy_kwargs())
    finally:
        venv.close()
    generator = torch.Generator().manual_seed(seed)
    for k in range(n_checkpoints):
        with torch.no_grad():
            for p in model.policy.parameters():
                p.add_(0.01 * torch.randn(p.shape, generator=generator))
        model.num_timesteps = (k + 1) * 1000
        save_checkpoint(model, root, {"stage_switches": [], "steps": n_checkpoints * 1000})
    atomic_write_json(root / "manifest.json", {"run_name": "bench-probes", "env": {"id": ENV_ID, "kwargs": kwargs},
                                               "seed": seed})
    return root, int(model.policy.lstm_actor.hidden_size)


def _random_episode(run: Any, steps: int, seed: int) -> Any:
    import numpy as np

    from tolman.probes.trajectory import Episode, Trajectory

    env = run.make_env()
    rng = np.random.default_rng(seed)
    try:
        obs, info = env.reset(seed=seed)
        ep = Episode([], [], [], [], [], [], np.zeros(2), False)
        for _ in range(steps):
            action = int(rng.integers(3))
            ep.add_step(obs, action, info)
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        ep.end_position = info["agent_pos"]
    finally:
        env.close()
    return Trajectory.from_episodes([ep], {"kind": "bench"})


def measure_rnn_distance_speed(n_checkpoints: int = 20, steps: int = 3000, baseline_checkpoints: int = 2,
                               seed: int = 0, torch_threads: int = 1) -> ProbeSpeed:
    import numpy as np
    import torch

    from tolman.probes.loader import load_run
    from tolman.probes.rnn_distance import rnn_distance_rows

    torch.set_num_threads(torch_threads)
    with tempfile.TemporaryDirectory() as tmp:
        root, hidden = _make_run(Path(tmp) / "run", n_checkpoints, steps, seed)
        run = load_run(root)
        traj = _random_episode(run, steps, seed)
        run.load(run.steps[0])  # first-load costs (imports, torch's lazy optimiser set-up) are not the probe's
        t0, c0 = time.perf_counter(), time.process_time()
        rows, _ = rnn_distance_rows(run, traj, run.steps, progress=False)
        fast, fast_cpu = time.perf_counter() - t0, time.process_time() - c0
        assert len(rows) == n_checkpoints
        t0 = time.perf_counter()
        for step in run.steps[:baseline_checkpoints]:
            model = run.load_model(step)
            state = None
            for t in range(traj.n_steps):
                _, state = model.predict(traj.obs[t], state=state, episode_start=np.array([t == 0]))
        predict = (time.perf_counter() - t0) / baseline_checkpoints
    obs = traj.obs.shape[1:3]
    return ProbeSpeed(n_checkpoints, traj.n_steps, f"{obs[1]}x{obs[0]}", hidden, torch_threads, round(fast, 2),
                      round(fast_cpu, 2), round(fast / n_checkpoints, 3), round(predict, 3),
                      round(predict * n_checkpoints, 1), round(predict * n_checkpoints / fast, 1), GOAL_S,
                      fast <= GOAL_S)


def _run(args: argparse.Namespace) -> int:
    from tolman.agents.rundir.files import atomic_write_csv
    from tolman.validation import positive_int

    for name in ("checkpoints", "steps", "baseline_checkpoints", "torch_threads"):
        positive_int(f"--{name.replace('_', '-')}", getattr(args, name))
    row = measure_rnn_distance_speed(args.checkpoints, args.steps, min(args.baseline_checkpoints, args.checkpoints),
                                     args.seed, args.torch_threads)
    print(f"rnn-distance: {row.checkpoints} checkpoints x {row.trajectory_steps} steps in {row.fast_s} s "
          f"({row.fast_cpu_s} s of CPU) "
          f"(goal <= {GOAL_S:.0f} s: {'met' if row.met else 'NOT met'}); step-by-step predict would take "
          f"~{row.predict_estimated_s} s ({row.speedup}x slower)")
    values = asdict(row)
    width = max(len(k) for k in values)
    for key, value in values.items():
        print(f"  {key:<{width}}  {value}")
    atomic_write_csv(args.csv, [values], list(values))
    print(f"wrote {args.csv}")
    return 0


def add_bench_probes_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``probes`` to ``tolman bench`` (for :data:`tolman.bench.BENCHES`)."""
    parser = subparsers.add_parser("probes", help="rnn-distance speed: 20 checkpoints x 3000 steps (goal <= 60 s)")
    parser.add_argument("--checkpoints", type=int, default=20, help="checkpoints to replay (default 20)")
    parser.add_argument("--steps", type=int, default=3000, help="trajectory length (default 3000)")
    parser.add_argument("--baseline-checkpoints", type=int, default=2,
                        help="checkpoints the step-by-step baseline is timed on (default 2)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--torch-threads", type=int, default=1, help="torch intra-op threads (default 1)")
    from tolman.bench import CSV_HELP, default_csv

    parser.add_argument("--csv", type=Path, default=default_csv("probes"), help=CSV_HELP)
    parser.set_defaults(func=_run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """``python -m tolman.probes.bench``: the same bench, until ``tolman bench`` lists it."""
    parser = argparse.ArgumentParser(prog="python -m tolman.probes.bench")
    add_bench_probes_parser(parser.add_subparsers(dest="bench", required=True))
    args = parser.parse_args(["probes", *(argv if argv is not None else sys.argv[1:])])
    try:
        from tolman.validation import output_file

        output_file("--csv", args.csv, create_parents=True)
        return args.func(args)
    except ValueError as exc:
        print(f"tolman: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
