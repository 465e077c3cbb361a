"""Issue 23's room diagnosis, the supervised half: can the room recipe's CNN tell the target from the other object?

No room policy uses its goal by 150k (``tolman probe goal-use``: touch accuracy about 0.5, and the critic's ``V``
before a target touch equals its ``V`` before a wrong one). That is either a representation the network cannot
form at 42×42, or one that RL does not teach it. This script separates the two: it collects frames of a scripted
approach to one of the two objects (turn toward it and walk, 15 % random actions) from ``Tolman/RoomSeen-v0``,
keeps those with the chosen object within 40° of the view's centre, and trains the recipe's ``CompactCNN`` (its
goal fused as in the recipe) plus a 64-unit head, supervised, on two labels:

* ``kind``: which object is approached (card or skull), from the image alone;
* ``match``: whether it is the target, from the image and the goal: what the critic and the policy need.

Accuracy on frames of held-out episodes (other seeds) is reported per distance to the object. A run takes about
2 minutes on one core.

    python scripts/room_discrimination.py --out results/tuning-maze/room_discrimination.csv
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from torch import nn

import tolman  # noqa: F401  (registers the ids)
from tolman.agents.learners.networks import CompactCNN

#: The default recipe's room convs (agents/train/default.yaml) and the maze's two-layer stack.
CONVS = {"room": [[16, 5, 2], [32, 3, 2], [32, 3, 2]], "maze": [[16, 5, 2], [32, 3, 2]]}
DISTANCE_BINS = ((0.0, 1.0), (1.0, 2.0), (2.0, 3.0), (3.0, 10.0))
COLUMNS = ("convs", "label", "goal_fusion", "accuracy", *(f"acc_{lo:g}_{hi:g}m" for lo, hi in DISTANCE_BINS),
           *(f"n_{lo:g}_{hi:g}m" for lo, hi in DISTANCE_BINS), "train_frames", "test_frames", "seconds")


def collect(n_episodes: int, seed: int) -> dict[str, np.ndarray]:
    """Frames (and their goal, approached object and distance) of scripted approaches, one object per episode."""
    env = gym.make("Tolman/RoomSeen-v0")
    rng = np.random.default_rng(seed)
    frames: dict[str, list] = {"image": [], "goal": [], "kind": [], "distance": []}
    try:
        for episode in range(n_episodes):
            obs, _ = env.reset(seed=seed * 1_000_003 + episode)
            room = env.unwrapped
            kind = int(rng.integers(2))
            ox, oy = room._episode.extra["objects"][kind]
            for _ in range(50):
                bearing = math.atan2(oy - room._y, ox - room._x) - room._yaw
                bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
                if abs(bearing) < math.radians(40):
                    frames["image"].append(obs["image"])
                    frames["goal"].append(int(obs["goal"]))
                    frames["kind"].append(kind)
                    frames["distance"].append(math.hypot(ox - room._x, oy - room._y))
                if rng.random() < 0.15:
                    action = int(rng.integers(3))
                else:  # 1 turns left (yaw up), 2 right
                    action = 0 if abs(bearing) < math.radians(10) else (1 if bearing > 0 else 2)
                obs, _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    break
    finally:
        env.close()
    return {k: np.asarray(v) for k, v in frames.items()}


def train_and_test(train: dict[str, np.ndarray], test: dict[str, np.ndarray], convs: str, label: str,
                   goal_fusion: str, epochs: int, seed: int) -> dict[str, object]:
    """Train the CNN and head on ``train``; accuracy on ``test``, overall and per distance bin."""
    torch.manual_seed(seed)

    def tensors(data: dict[str, np.ndarray]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        images = torch.from_numpy(data["image"]).permute(0, 3, 1, 2).float() / 255.0
        goals = nn.functional.one_hot(torch.from_numpy(data["goal"]).long(), 2).float()
        target = data["kind"] if label == "kind" else (data["goal"] == data["kind"]).astype(np.int64)
        return images, goals, torch.from_numpy(np.asarray(target)).long()

    x, g, y = tensors(train)
    x_test, g_test, y_test = tensors(test)
    space = spaces.Dict({"image": spaces.Box(0, 255, tuple(x.shape[1:]), np.uint8), "goal": spaces.Discrete(2)})
    net = CompactCNN(space, features_dim=128, convs=CONVS[convs], goal_fusion=goal_fusion)
    head = nn.Sequential(nn.ReLU(), nn.Linear(128, 64), nn.ReLU(), nn.Linear(64, 2))
    optimiser = torch.optim.Adam([*net.parameters(), *head.parameters()], lr=5e-4)
    start = time.perf_counter()
    for _ in range(epochs):
        order = torch.randperm(len(x))
        for i in range(0, len(order), 128):
            batch = order[i:i + 128]
            loss = nn.functional.cross_entropy(head(net({"image": x[batch], "goal": g[batch]})), y[batch])
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
    with torch.no_grad():
        predicted = torch.cat([head(net({"image": x_test[i:i + 512], "goal": g_test[i:i + 512]})).argmax(1)
                               for i in range(0, len(x_test), 512)])
    correct = (predicted == y_test).numpy()
    distance = test["distance"]
    row: dict[str, object] = {"convs": convs, "label": label, "goal_fusion": goal_fusion,
                              "accuracy": round(float(correct.mean()), 4)}
    for lo, hi in DISTANCE_BINS:
        inside = (distance >= lo) & (distance < hi)
        row[f"acc_{lo:g}_{hi:g}m"] = round(float(correct[inside].mean()), 4) if inside.any() else None
        row[f"n_{lo:g}_{hi:g}m"] = int(inside.sum())
    row.update(train_frames=len(x), test_frames=len(x_test), seconds=round(time.perf_counter() - start, 1))
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--train-episodes", type=int, default=1500)
    parser.add_argument("--test-episodes", type=int, default=400)
    parser.add_argument("--epochs", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cases", nargs="+", default=["room:kind:concat", "room:match:concat", "room:match:gated"],
                        help="CONVS:LABEL:FUSION, LABEL kind or match, FUSION concat or gated")
    parser.add_argument("--out", type=Path, required=True, help="CSV to write")
    args = parser.parse_args(argv)
    cases = [case.split(":") for case in args.cases]
    for case in cases:
        if len(case) != 3 or case[0] not in CONVS or case[1] not in ("kind", "match") \
                or case[2] not in ("concat", "gated"):
            print(f"--cases: {':'.join(case)!r} is not CONVS:LABEL:FUSION ({'/'.join(CONVS)}, kind/match, "
                  f"concat/gated)", file=sys.stderr)
            return 2
    torch.set_num_threads(1)
    train, test = collect(args.train_episodes, args.seed + 1), collect(args.test_episodes, args.seed + 2)
    rows = []
    for convs, label, fusion in cases:
        rows.append(train_and_test(train, test, convs, label, fusion, args.epochs, args.seed))
        print(", ".join(f"{k} {v}" for k, v in rows[-1].items()), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    with tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
