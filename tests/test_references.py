"""tolman.references.import_reference: the one loader behind recipe classes, --potential/--success, --policy and
env entry points."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import pytest

from tolman.references import import_reference
from tolman.wrappers import RewardSchedule, load_potential

USER_FILE = '''
import math

def phi(obs, info):
    return -abs(float(obs[0]))

class Holder:
    def method(self):
        return 1
'''


@pytest.fixture()
def user_file(tmp_path: Path) -> Path:
    path = tmp_path / "my_potentials.py"
    path.write_text(USER_FILE)
    return path


def test_a_module_reference_and_a_dotted_attribute() -> None:
    assert import_reference("os.path:join", "x") is __import__("os").path.join
    assert import_reference("pathlib:Path.cwd", "x") == Path.cwd


def test_a_file_reference_is_imported_once_per_process(user_file: Path) -> None:
    phi = import_reference(f"{user_file}:phi", "--potential")
    assert phi([-2.0], {}) == -2.0
    assert import_reference(f"{user_file}:Holder.method", "x").__qualname__ == "Holder.method"
    assert import_reference(f"{user_file}:phi", "x") is phi  # the same module object, not a second import


def test_a_potential_from_a_file_shapes_an_env(user_file: Path) -> None:
    env = RewardSchedule(gym.make("CartPole-v1"), f"{user_file}:phi", gamma=0.99, reward="dense")
    obs, info = env.reset(seed=0)
    assert info["potential"] == pytest.approx(-abs(float(obs[0])))  # Φ of the first observation, from the file
    obs, _, terminated, _, info = env.step(0)
    assert not terminated and info["potential"] == pytest.approx(-abs(float(obs[0])))
    assert load_potential(f"{user_file}:phi") is import_reference(f"{user_file}:phi", "x")
    env.close()


@pytest.mark.parametrize(("spec", "message"), [
    ("no_colon", "--flag must look like 'package.module:attr'"),
    (":attr", "must look like"),
    ("os:", "must look like"),
    ("os:path..join", "must look like"),
    (3, "must look like"),
    ("no_such_module_xyz:f", "--flag no_such_module_xyz:f: cannot import module 'no_such_module_xyz'"),
    ("os:no_such_attr", "os has no attribute 'no_such_attr'"),
    ("/no/such/file.py:f", "no such file /no/such/file.py"),
])
def test_a_bad_reference_is_one_value_error_naming_the_argument(spec: object, message: str) -> None:
    with pytest.raises(ValueError, match="^--flag") as raised:
        import_reference(spec, "--flag")
    assert message in str(raised.value) and "\n" not in str(raised.value)


def test_a_file_that_raises_while_importing_is_named(tmp_path: Path) -> None:
    bad = tmp_path / "broken.py"
    bad.write_text("raise RuntimeError('boom\\nsecond line')\n")
    with pytest.raises(ValueError, match=r"importing .*broken.py raised RuntimeError: boom second line"):
        import_reference(f"{bad}:f", "--potential")
    with pytest.raises(ValueError, match="raised RuntimeError"):  # not cached half-imported: fails again
        import_reference(f"{bad}:f", "--potential")
