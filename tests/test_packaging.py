"""The installed package is what ``import tolman`` finds from any working directory.

``git clone`` names the clone ``tolman``; in its parent folder that folder (no ``__init__.py``) used to be imported as
an empty namespace package ahead of the editable install, so no env was registered. The clone's own root must work
too (``python -m pytest`` there puts it first on sys.path), and so must a plain folder elsewhere.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PROBE = """
import gymnasium as gym, tolman, tolman.mazes, tolman.agents.train, tolman.probes
assert tolman.__file__ is not None, tolman.__path__
print(gym.spec("Tolman/CrossMaze-v0").id)
"""


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONSAFEPATH")}
    return env


def _shadow(tmp_path: Path) -> Path:
    """A folder whose child ``tolman`` is the repository root, as in the parent of a fresh clone."""
    parent = tmp_path / "parent"
    parent.mkdir()
    try:
        (parent / "tolman").symlink_to(ROOT, target_is_directory=True)
    except OSError:  # no symlinks here: a copy of the top level is the same shadow
        shutil.copytree(ROOT, parent / "tolman", ignore=shutil.ignore_patterns(".venv", "runs", "build", ".git"))
    return parent


@pytest.mark.parametrize("where", ["parent_of_clone", "clone_root", "elsewhere"])
def test_import_tolman_registers_the_envs_from_any_folder(where: str, tmp_path: Path) -> None:
    cwd = {"parent_of_clone": lambda: _shadow(tmp_path), "clone_root": lambda: ROOT, "elsewhere": lambda: tmp_path}
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=cwd[where](), env=_env(), capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "Tolman/CrossMaze-v0"


def test_the_cli_runs_in_the_parent_of_a_clone(tmp_path: Path) -> None:
    parent = _shadow(tmp_path)
    script = shutil.which("tolman", path=str(Path(sys.executable).parent))
    cmd = [script, "--help"] if script else [sys.executable, "-m", "tolman.cli", "--help"]
    out = subprocess.run(cmd, cwd=parent, env=_env(), capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "usage: tolman" in out.stdout
    # the subcommands' registry lookups see the envs: `sweep` failed every trial with "known envs:" (empty)
    out = subprocess.run([sys.executable, "-c", "from tolman.registry import env_ids; print(len(env_ids()))"],
                         cwd=parent, env=_env(), capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and int(out.stdout.split()[-1]) > 0, out.stderr
