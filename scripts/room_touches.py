"""Issue 23's room diagnosis: does a room policy tell the target from the other object?

A policy that walks into whichever object it meets first succeeds in about half the episodes it touches something
in, so the rooms' success is capped near 0.5 until the policy uses its goal input. Two readings:

* ``table RUN_DIR...``: from each run's final held-out evaluation (``eval.csv``, committed), the shares of episodes
  that touched the target (success), the wrong object and nothing (timeout), and the touch accuracy
  target / (target + wrong) with its exact (Clopper–Pearson) 95 % interval. The wrong share is recovered from the
  unshaped mean return, exactly for the room's rewards (+10 target, -1 wrong, -0.1 at the timeout, -0.01 per
  step): ``R = 10.1 s - 0.9 w - 0.1 - 0.01 L``.
* ``flip CHECKPOINT.zip --env ID``: the checkpoint plays the same seeded episodes twice, once with the true goal
  and once with it flipped (card <-> skull). A policy that ignores its goal touches the card equally often under
  either goal, and the true target in the same share of its touches under either.

    python scripts/room_touches.py table results/tuning-maze/runs-K-room/*
    python scripts/room_touches.py flip runs/K-room/Tolman-RoomSeen-v0__default__sparse__s3/checkpoints/step_150528.zip
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from tolman.agents.leaderboard.tables import clopper_pearson

TARGET, WRONG, TIMEOUT, LIVING = 10.0, -1.0, -0.1, 0.01


def touches(success: float, mean_return: float, mean_length: float) -> tuple[float, float]:
    """(wrong share, timeout share) of an evaluation, from its success share, mean unshaped return and length."""
    wrong = ((TARGET - TIMEOUT) * success + TIMEOUT - LIVING * mean_length - mean_return) / (-WRONG + TIMEOUT)
    return wrong, 1.0 - success - wrong


def table(run_dirs: list[Path]) -> None:
    print("| run | held-out success | wrong object | timeout | touch accuracy [95 % CI] |")
    print("|---|---|---|---|---|")
    pooled: dict[str, list[int]] = {}
    for run_dir in run_dirs:
        rows = [r for r in csv.DictReader(open(run_dir / "eval.csv")) if r["goal"] == "all"]
        if not rows:
            sys.exit(f"room_touches: {run_dir} has no 'all' evaluations")
        last = rows[-1]
        n = int(last["n_episodes"])
        success = float(last["success_rate"])
        wrong, timeout = touches(success, float(last["return"]), float(last["episode_length"]))
        hits, touched = round(success * n), round((success + wrong) * n)
        low, high = clopper_pearson(hits / touched, touched)
        print(f"| {run_dir.parent.name}/{run_dir.name} | {success:.3f} | {wrong:.3f} | {timeout:.3f} | "
              f"{hits / touched:.2f} [{low:.2f}, {high:.2f}] of {touched} |")
        group = pooled.setdefault(run_dir.parent.name, [0, 0])
        group[0] += hits
        group[1] += touched
    for name, (hits, touched) in pooled.items():
        low, high = clopper_pearson(hits / touched, touched)
        print(f"| {name}, pooled | | | | {hits / touched:.2f} [{low:.2f}, {high:.2f}] of {touched} |")


def flip(checkpoint: Path, env_id: str, episodes: int, seed: int) -> None:
    import gymnasium as gym
    from sb3_contrib import RecurrentPPO

    import tolman  # noqa: F401  (registers the ids)

    model = RecurrentPPO.load(checkpoint, device="cpu")
    env = gym.make(env_id)

    def play(episode_seed: int, flipped: bool) -> tuple[int, str]:
        obs, _ = env.reset(seed=episode_seed)
        goal, state, start = int(obs["goal"]), None, np.ones((1,), dtype=bool)
        while True:
            shown = {"image": obs["image"], "goal": np.int64(1 - goal if flipped else goal)}
            action, state = model.predict(shown, state=state, episode_start=start, deterministic=False)
            start = np.zeros((1,), dtype=bool)
            obs, reward, terminated, truncated, _ = env.step(int(action))
            if terminated or truncated:
                if not terminated:
                    return goal, "nothing"
                target_touched = reward > 0
                return goal, ("card" if (goal == 0) == target_touched else "skull")

    for flipped in (False, True):
        counts = Counter(play(seed + i, flipped) for i in range(episodes))
        # The true target's kind is in each key, so the two passes are scored alike: a policy that uses its goal
        # touches the true target above half the time with the true goal and below half with the flipped one.
        hits = counts[(0, "card")] + counts[(1, "skull")]
        touched = hits + counts[(0, "skull")] + counts[(1, "card")]
        share = "no touches"
        if touched:
            low, high = clopper_pearson(hits / touched, touched)
            share = f"{hits / touched:.2f} [{low:.2f}, {high:.2f}]"
        label = "flipped goal" if flipped else "true goal"
        print(f"{checkpoint}: {label}: true target touched in {hits} of {touched} touches ({share}), "
              f"nothing in {episodes - touched}; {dict(sorted(counts.items()))}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("table", help="touch shares and accuracy from run directories' eval.csv")
    t.add_argument("run_dirs", nargs="+", type=Path)
    f = sub.add_parser("flip", help="replay seeded episodes with the true and the flipped goal")
    f.add_argument("checkpoint", type=Path)
    f.add_argument("--env", default="Tolman/RoomSeen-v0")
    f.add_argument("--episodes", type=int, default=100)
    f.add_argument("--seed", type=int, default=10_000)
    args = parser.parse_args()
    if args.command == "table":
        table(args.run_dirs)
    else:
        flip(args.checkpoint, args.env, args.episodes, args.seed)


if __name__ == "__main__":
    main()
