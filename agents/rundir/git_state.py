"""The git state that defines a run's code version: which files count as code (:data:`CODE_PATHS`), the checkout's
SHA and uncommitted code changes when a session starts (:func:`git_info`), and a commit's code tree
(:func:`tree_id`). Only ``subprocess`` and ``hashlib``, so the leaderboard can use it without importing torch."""

from __future__ import annotations

import functools
import hashlib
import subprocess
from pathlib import Path
from typing import Any

__all__ = ["CODE_PATHS", "git_info", "tree_id"]

#: Paths (from the repository root) whose state defines a run's code version: the training code, not docs,
#: results or probes. A run is ``dirty`` only when one of them has uncommitted changes, since a README edit
#: while a sweep starts trials changes nothing a trial computes.
CODE_PATHS = ("tolman", "mazes", "agents", "pyproject.toml")


def git_info(root: Path | None = None) -> dict[str, Any]:
    """SHA of the checkout at ``root`` (default: the one the ``tolman`` package is imported from), whether
    :data:`CODE_PATHS` had uncommitted changes (``dirty``) and which files (``dirty_paths``); None values outside
    git."""
    root = root or Path(__file__).resolve().parent
    try:
        sha = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5, check=True).stdout.strip()
        status = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", "--",
                                 *(f":(top){path}" for path in CODE_PATHS)],
                                capture_output=True, text=True, timeout=5, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return {"sha": None, "dirty": None, "dirty_paths": None}
    paths = sorted(line[3:] for line in status.splitlines() if line.strip())
    return {"sha": sha or None, "dirty": bool(paths), "dirty_paths": paths}


@functools.lru_cache(maxsize=256)
def tree_id(sha: str) -> str | None:
    """A short hash of the git trees of :data:`CODE_PATHS` at commit ``sha``; None when this checkout lacks it."""
    root = Path(__file__).resolve().parents[2]  # agents/rundir/ -> the repository root
    try:
        proc = subprocess.run(["git", "-C", str(root), "ls-tree", sha, "--", *CODE_PATHS], capture_output=True,
                              text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    if proc.returncode != 0 or not proc.stdout.strip():
        return None
    return hashlib.sha1(proc.stdout.encode()).hexdigest()[:12]


