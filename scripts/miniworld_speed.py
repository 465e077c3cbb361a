"""MiniWorld steps/s with random actions, one CSV line per observation size (for ``docs/render.md``).

Run it in a venv of its own (MiniWorld pins pyglet and may move gymnasium; never install it into tolman's venv)
and under an X server, e.g.::

    python -m venv /work/mwvenv && /work/mwvenv/bin/pip install miniworld==2.1.0
    xvfb-run -a -s "-screen 0 1024x768x24" /work/mwvenv/bin/python scripts/miniworld_speed.py --obs 114x64 42x42

Prints ``env_id,obs,steps,steps_per_s`` (header first); the timing covers ``env.step`` with uniformly random
actions and the resets that episode ends need, after a 50-step warm-up, like ``tolman bench envs``.
"""

from __future__ import annotations

import argparse
import sys
import time


def parse_size(text: str) -> tuple[int, int]:
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.isdigit() and int(p) > 0 for p in parts):
        raise SystemExit(f"error: --obs must look like WIDTHxHEIGHT, e.g. 114x64; got {text!r}")
    return int(parts[0]), int(parts[1])


def measure(env_id: str, size: tuple[int, int], steps: int, seed: int) -> float:
    import gymnasium as gym
    import miniworld  # noqa: F401  (registers the MiniWorld-* ids)
    import numpy as np

    env = gym.make(env_id, obs_width=size[0], obs_height=size[1])
    try:
        rng = np.random.default_rng(seed)
        actions = rng.integers(0, env.action_space.n, size=steps + 50)
        env.reset(seed=seed)
        for a in actions[:50]:
            if any(env.step(int(a))[2:4]):
                env.reset()
        env.reset(seed=seed)
        t0 = time.perf_counter()
        for a in actions[50:]:
            obs, _, terminated, truncated, _ = env.step(int(a))
            if terminated or truncated:
                env.reset()
        elapsed = time.perf_counter() - t0
        assert obs.shape[:2] == (size[1], size[0]), obs.shape
    finally:
        env.close()
    return steps / elapsed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="MiniWorld-TMazeLeft-v0")
    parser.add_argument("--obs", nargs="+", default=["114x64", "42x42"], metavar="WxH")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.steps < 1:
        raise SystemExit("error: --steps must be a positive int")
    sizes = [parse_size(s) for s in args.obs]
    print("env_id,obs,steps,steps_per_s")
    for size in sizes:
        sps = measure(args.env, size, args.steps, args.seed)
        print(f"{args.env},{size[0]}x{size[1]},{args.steps},{sps:.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
