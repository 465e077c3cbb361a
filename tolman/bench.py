"""``tolman bench``: speed and horizon figures, printed as a table and written as CSV.

Speed goals live here rather than in timed tests: machines are noisy, so each figure comes with a baseline
measured in the same run (the raw ``getCameraImage`` rate of the same views) and is reported as a ratio.
"""

from __future__ import annotations

import argparse
import importlib
import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from tolman.atomic import write_csv_atomic
from tolman.registry import check_ids, env_accepts, env_ids, get_spec
from tolman.validation import output_file, positive_int

#: Other benches, as (module, function taking the ``bench`` subparsers): they live next to what they measure.
BENCHES: tuple[tuple[str, str], ...] = (
    ("tolman.agents.bench.cli", "add_bench_train_parser"),
    ("tolman.agents.bench.cli", "add_bench_vec_env_parser"),
    ("tolman.agents.bench.cli", "add_bench_eval_parser"),
    ("tolman.agents.bench.cli", "add_bench_sweep_parser"),
    ("tolman.agents.bench.cli", "add_bench_leaderboard_parser"),
    ("tolman.probes.bench", "add_bench_probes_parser"),
    ("tolman.render_bench", "add_bench_render_parser"),
)

#: MiniWorld ``MiniWorld-TMazeLeft-v0`` steps/s (Xvfb + llvmpipe), one process on the reference 2-core
#: machine, from the Foundation issue. A fixed reference, not re-measured here (MiniWorld needs an X server).
MINIWORLD_STEPS_PER_S: dict[tuple[int, int], float] = {(42, 42): 1395.0, (64, 64): 1145.0, (114, 64): 964.0}


def parse_size(text: str) -> tuple[int, int]:
    """``"114x64"`` → ``(114, 64)`` (width, height)."""
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.isdigit() and int(p) > 0 for p in parts):
        raise ValueError(f"--obs must look like WIDTHxHEIGHT with positive ints, e.g. 114x64; got {text!r}")
    return int(parts[0]), int(parts[1])


# --------------------------------------------------------------------------------------------- envs
@dataclass
class EnvSpeed:
    env_id: str
    obs: str
    steps: int
    env_steps_per_s: float
    raw_render_per_s: float
    step_over_render: float
    vs_miniworld: float | None


def measure_env_speed(env_id: str, steps: int, size: tuple[int, int] | None = None, seed: int = 0) -> EnvSpeed:
    """Single-process env steps/s with random actions, then the raw camera rate over the same poses.

    Both loops render exactly the same views, so ``step_over_render`` is the env's own overhead (motion,
    reward, info, depth conversion, TimeLimit) on top of rasterization.
    """
    kwargs = {} if size is None else {"obs_width": size[0], "obs_height": size[1]}
    env = gym.make(env_id, **kwargs)
    try:
        base = env.unwrapped
        rng = np.random.default_rng(seed)
        actions = rng.integers(0, 3, size=steps)
        env.reset(seed=seed)
        for a in actions[: min(50, steps)]:  # warm caches (projection matrix, first-frame setup)
            if any(env.step(int(a))[2:4]):
                env.reset()
        env.reset(seed=seed)
        poses = np.empty((steps, 3))
        t0 = time.perf_counter()
        for i, a in enumerate(actions):
            _, _, terminated, truncated, _ = env.step(int(a))
            poses[i] = base._x, base._y, base._yaw
            if terminated or truncated:
                env.reset()
        env_time = time.perf_counter() - t0
        w, h = base.obs_width, base.obs_height
        t0 = time.perf_counter()
        regions = base.regions
        for x, y, yaw in poses:
            if regions is not None:  # draw exactly the bodies the env drew for this view
                base._show_regions(regions.regions_at(x, y, margin=base._CLIP_MARGIN))
            base.world.render((x, y, base.eye_height), yaw, w, h, base.fov_degrees, base.near, base.far)
        raw_time = time.perf_counter() - t0
    finally:
        env.close()
    sps = steps / env_time
    peer = MINIWORLD_STEPS_PER_S.get((w, h))
    return EnvSpeed(env_id, f"{w}x{h}", steps, round(sps, 1), round(steps / raw_time, 1),
                    round(env_time / raw_time, 3), None if peer is None else round(sps / peer, 3))


def _print_table(rows: Sequence[object]) -> None:
    dicts = [asdict(r) for r in rows]  # type: ignore[call-overload]
    cols = list(dicts[0])
    cells = [[("-" if d[c] is None else str(d[c])) for c in cols] for d in dicts]
    widths = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(cols)]
    print("  ".join(c.ljust(w) for c, w in zip(cols, widths, strict=True)))
    for row in cells:
        print("  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)))


def _report(rows: Sequence[object], csv_path: Path) -> int:
    """Print the table and write it as CSV: every bench ends this way."""
    _print_table(rows)
    write_csv_atomic(csv_path, [asdict(r) for r in rows], list(asdict(rows[0])))
    print(f"wrote {csv_path}")
    return 0


def _run_envs(args: argparse.Namespace) -> int:
    ids = check_ids(args.ids) if args.ids else env_ids()
    steps = positive_int("--steps", args.steps)
    positive_int("--seed", args.seed, allow_zero=True)
    sizes = [parse_size(s) for s in args.obs] if args.obs else [None]
    jobs = [(i, s) for i in ids for s in sizes]
    rows = [measure_env_speed(i, steps, s, args.seed) for i, s in tqdm(jobs, desc="bench envs", unit="env")]
    return _report(rows, args.csv)


# ------------------------------------------------------------------------------------------ horizon
#: Episode limits ``tolman bench horizon`` reports by default: the old cross-maze limit (about 10x the shortest
#: path), two steps up, and the paper's 20,000. Each env gets those up to its registered limit, plus that limit.
HORIZON_LIMITS: tuple[int, ...] = (500, 2_000, 5_000, 20_000)


@dataclass
class Horizon:
    """Random-policy success of one goal within one episode limit.

    ``max_episode_steps`` is the limit of the row (``registered``: the env's own); ``random_mean_length`` counts
    walks still running at the limit at the limit, as a truncated episode would.
    """

    env_id: str
    goal: int
    max_episode_steps: int
    registered: bool
    shortest_steps: int | None
    random_success: float
    random_episodes: int
    random_mean_length: float


def shortest_path_steps(env: gym.Env, max_states: int = 400_000) -> int | None:
    """Fewest actions from the current (reset) pose to success, by BFS over the exact motion model.

    Poses closer than 1 mm / 1 mrad are merged, so lattice-aligned motions (90° turns) merge exactly and
    sliding along obstacles does not blow up the search (a merge can shift the count by at most a step);
    ``None`` when the reachable set exceeds ``max_states`` or no success is reachable.
    """
    base = env.unwrapped
    start = (base._x, base._y, base._yaw % (2 * math.pi))

    def key(p: tuple[float, float, float]) -> tuple[int, int, int]:
        return round(p[0] * 1e3), round(p[1] * 1e3), round((p[2] % (2 * math.pi)) * 1e3)

    seen = {key(start)}
    frontier: deque[tuple[tuple[float, float, float], int]] = deque([(start, 0)])
    while frontier:
        pose, depth = frontier.popleft()
        for action in range(3):
            nxt = base.motion.step(*pose, action)
            k = key(nxt)
            if k in seen:
                continue
            _, terminated, success = base._task(nxt[0], nxt[1])
            if success:
                return depth + 1
            if terminated:
                continue
            seen.add(k)
            if len(seen) > max_states:
                return None
            frontier.append((nxt, depth + 1))
    return None


def random_walk(env: gym.Env, actions: Sequence[int]) -> tuple[int, bool]:
    """``(length, success)`` of the episode that plays ``actions`` from the current (reset) pose.

    ``length`` is the step that terminated the episode, or ``len(actions)`` if none did. The walk runs the env's
    own motion model and task without rendering: a random policy does not look at its frames, and a 20,000-step
    walk then costs milliseconds instead of seconds (the same episode as ``env.step``, tested).
    """
    base = env.unwrapped
    x, y, yaw = base._x, base._y, base._yaw
    for t, action in enumerate(actions, 1):
        x, y, yaw = base.motion.step(x, y, yaw, int(action))
        _, terminated, success = base._task(x, y)
        if terminated:
            return t, bool(success)
    return len(actions), False


def horizon_limits(registered: int, limits: Sequence[int] = HORIZON_LIMITS) -> list[int]:
    """The limits reported for an env registered with ``registered`` steps: ``limits`` up to it, and it."""
    return sorted({int(limit) for limit in limits if limit <= registered} | {int(registered)})


def measure_horizon(env_id: str, episodes: int, seed: int = 0,
                    limits: Sequence[int] = HORIZON_LIMITS) -> list[Horizon]:
    """Per goal and limit: the shortest path and how often a uniformly random policy succeeds within the limit.

    One random walk per episode, as long as the largest limit, answers every limit at once: it succeeds within
    ``L`` if it reached the goal by step ``L``.
    """
    kwargs: dict = {"obs_width": 8, "obs_height": 8}  # success does not depend on the picture
    spec = get_spec(env_id)
    if spec is not None and spec.eval_split.per_goal and spec.eval_split.env_id in (None, env_id):
        kwargs.update(spec.eval_split.kwargs)  # e.g. CrossMaze's split="eval" cycles every goal, held-out included
    env = gym.make(env_id, **kwargs)
    registered = int(env.spec.max_episode_steps)
    reported = horizon_limits(registered, limits)
    rng = np.random.default_rng(seed)
    walks: dict[int, list[tuple[int, bool]]] = {}
    shortest: dict[int, list[int | None]] = {}
    try:
        env.reset(seed=seed)
        for _ in tqdm(range(episodes), desc=f"horizon {env_id}", unit="ep", leave=False):
            _, info = env.reset()
            goal = int(info["goal_index"])
            if len(shortest.setdefault(goal, [])) < 3:  # three tries: a search that gives up costs seconds
                shortest[goal].append(shortest_path_steps(env))
            walks.setdefault(goal, []).append(random_walk(env, rng.integers(3, size=reported[-1])))
    finally:
        env.close()
    rows = []
    for goal in sorted(walks):
        lengths = np.array([length for length, _ in walks[goal]])
        wins = np.array([success for _, success in walks[goal]])
        found = [steps for steps in shortest.get(goal, []) if steps is not None]
        best = int(np.median(found)) if found else None
        for limit in reported:
            rows.append(Horizon(env_id, goal, limit, limit == registered, best,
                                round(float(np.mean(wins & (lengths <= limit))), 3), len(lengths),
                                round(float(np.mean(np.minimum(lengths, limit))), 1)))
    return rows


def _run_horizon(args: argparse.Namespace) -> int:
    ids = check_ids(args.ids) if args.ids else env_ids()
    episodes = positive_int("--episodes", args.episodes)
    positive_int("--seed", args.seed, allow_zero=True)
    limits = [positive_int("--limits", limit) for limit in args.limits]
    rows = [r for i in ids for r in measure_horizon(i, episodes, args.seed, limits)]
    return _report(rows, args.csv)


# ------------------------------------------------------------------------------------------ culling
@dataclass
class CullingSpeed:
    env_id: str
    obs: str
    poses: int
    culled_frames_per_s: float
    unculled_frames_per_s: float
    speedup: float


def measure_culling(env_id: str, size: tuple[int, int] | None = None, repeats: int = 3) -> CullingSpeed:
    """Frames/s over every open cell × 4 headings (the whole maze, evenly), with and without occlusion
    culling, interleaved so machine noise hits both alike. The unculled baseline is the single merged mesh;
    that culling never changes a frame is tested (``tests/test_regions.py``), not benched."""
    kwargs = {} if size is None else {"obs_width": size[0], "obs_height": size[1]}
    envs = {cull: gym.make(env_id, occlusion_culling=cull, **kwargs) for cull in (True, False)}
    try:
        bases = {cull: env.unwrapped for cull, env in envs.items()}
        for env in envs.values():
            env.reset(seed=0)
        layout = bases[True].layout
        poses = [(*layout.cell_center(r, c), k * math.pi / 2) for r, row in enumerate(layout.rows)
                 for c, ch in enumerate(row) if ch != "#" for k in range(4)]
        times = {True: 0.0, False: 0.0}
        for _ in range(repeats):
            for cull in (True, False):
                base = bases[cull]
                t0 = time.perf_counter()
                for x, y, yaw in poses:
                    base._x, base._y, base._yaw = x, y, yaw
                    base._camera(base.obs_width, base.obs_height)
                times[cull] += time.perf_counter() - t0
        w, h = bases[True].obs_width, bases[True].obs_height
    finally:
        for env in envs.values():
            env.close()
    n = repeats * len(poses)
    return CullingSpeed(env_id, f"{w}x{h}", len(poses), round(n / times[True], 1), round(n / times[False], 1),
                        round(times[False] / times[True], 3))


def has_regions(env_id: str) -> bool:
    """Whether the env's layout is cut into curtain regions (only those gain from culling)."""
    env = gym.make(env_id, obs_width=8, obs_height=8)
    try:
        return env.unwrapped.regions is not None
    finally:
        env.close()


def _run_culling(args: argparse.Namespace) -> int:
    sizes = [parse_size(s) for s in args.obs] if args.obs else [None]
    repeats = positive_int("--repeats", args.repeats)
    if args.ids:
        ids = check_ids(args.ids)
        unculled = [i for i in ids if not env_accepts(i, "occlusion_culling")]
        if unculled:
            raise ValueError(f"--ids: {', '.join(unculled)} cannot be culled (no occlusion_culling kwarg); ids that "
                             f"can: {', '.join(i for i in env_ids() if env_accepts(i, 'occlusion_culling'))}")
    else:
        ids = [i for i in env_ids() if env_accepts(i, "occlusion_culling") and has_regions(i)]
    jobs = [(i, s) for i in ids for s in sizes]
    rows = [measure_culling(i, s, repeats) for i, s in tqdm(jobs, desc="bench culling", unit="size")]
    return _report(rows, args.csv)


# ------------------------------------------------------------------------------------------- parser
#: Where every bench writes its CSV unless ``--csv`` says otherwise: under ``runs/`` (ignored by git), so that a
#: bench run inside a clone never overwrites the measured tables kept in ``results/``.
DEFAULT_CSV_DIR = Path("runs/bench")
CSV_HELP = "the CSV to write (default: runs/bench/bench_<name>.csv; the tables in results/ are only written when " \
           "named here)"


def default_csv(name: str) -> Path:
    """The default ``--csv`` of ``tolman bench NAME``."""
    return DEFAULT_CSV_DIR / f"bench_{name}.csv"


def _check_csv_first(func: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """``func`` with its ``--csv`` checked before the bench runs (a directory used to fail after minutes)."""
    def run(args: argparse.Namespace) -> int:
        output_file("--csv", args.csv, create_parents=True)
        return func(args)

    return run


def add_bench_parser(subparsers: argparse._SubParsersAction) -> None:
    bench = subparsers.add_parser("bench", help="speed and horizon benchmarks (tables + CSV)")
    sub = bench.add_subparsers(dest="bench", required=True)

    envs = sub.add_parser("envs", help="single-process env steps/s vs the raw camera rate of the same views")
    envs.add_argument("--ids", nargs="+", metavar="ID",
                      help="env ids, or module:Id to import a module that registers its own (default: all registered)")
    envs.add_argument("--steps", type=int, default=2000, help="steps per env and size (default 2000)")
    envs.add_argument("--obs", nargs="+", metavar="WxH", help="observation sizes, e.g. 42x42 114x64 "
                      "(default: each env's own)")
    envs.add_argument("--seed", type=int, default=0)
    envs.add_argument("--csv", type=Path, default=default_csv("envs"), help=CSV_HELP)
    envs.set_defaults(func=_run_envs)

    horizon = sub.add_parser("horizon", help="shortest path vs random-policy success within episode limits")
    horizon.add_argument("--ids", nargs="+", metavar="ID",
                         help="env ids, or module:Id (default: all registered)")
    horizon.add_argument("--episodes", type=int, default=150, help="random-policy episodes per env")
    horizon.add_argument("--limits", type=int, nargs="+", default=list(HORIZON_LIMITS), metavar="STEPS",
                         help="episode limits to report, each env's up to its registered limit, which is always "
                              "reported (default: 500 2000 5000 20000)")
    horizon.add_argument("--seed", type=int, default=0)
    horizon.add_argument("--csv", type=Path, default=default_csv("horizon"), help=CSV_HELP)
    horizon.set_defaults(func=_run_horizon)

    culling = sub.add_parser("culling", help="frames/s with and without curtain occlusion culling")
    culling.add_argument("--ids", nargs="+", metavar="ID",
                         help="env ids (default: every registered id whose layout has curtain regions)")
    culling.add_argument("--obs", nargs="+", metavar="WxH", help="observation sizes (default 114x64)")
    culling.add_argument("--repeats", type=int, default=3, help="passes over all poses (default 3)")
    culling.add_argument("--csv", type=Path, default=default_csv("culling"), help=CSV_HELP)
    culling.set_defaults(func=_run_culling)

    for module, func in BENCHES:
        getattr(importlib.import_module(module), func)(sub)
    for parser in sub.choices.values():  # every bench, those of other modules too
        parser.set_defaults(func=_check_csv_first(parser.get_default("func")))
