"""One writer per RUN_DIR: an exclusive OS lock on ``RUN_DIR/.lock`` for the whole of a training session.

``fcntl.flock`` locks belong to the open file, so the kernel drops the lock when its holder dies, however it
dies (SIGKILL included): there is never a stale lock to clean up, and the lock file itself is left in place on
purpose (deleting it would let a second process lock a new file of the same name while the first still holds
the old one). The holder writes its PID into the file so that a refused process can name it.

``tolman train`` takes this lock before it reads or writes anything in the RUN_DIR; ``tolman sweep`` uses the
same :func:`run_dir_lock` to skip (or wait for) trials another process is training.
"""

from __future__ import annotations

import errno
import fcntl
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["LOCK_NAME", "RunDirLocked", "lock_holder", "run_dir_lock"]

#: The lock file's name inside a RUN_DIR (a dot file: tools that list a run's results skip it).
LOCK_NAME = ".lock"


class RunDirLocked(ValueError):
    """Another process holds the RUN_DIR's lock (a ``ValueError``, so the CLI exits 2 with one line).

    :ivar run_dir: the locked RUN_DIR.
    :ivar pid: the holder's PID as it wrote it into the lock file (None if it had not written it yet).
    """

    def __init__(self, run_dir: Path, pid: int | None) -> None:
        holder = f"PID {pid}" if pid is not None else "another process (PID not yet written)"
        super().__init__(f"{run_dir} is being trained by {holder}; wait for it to finish or choose another --out")
        self.run_dir = run_dir
        self.pid = pid


def lock_holder(run_dir: Path) -> int | None:
    """The PID written in ``run_dir``'s lock file (whether or not it still holds it); None if there is none."""
    try:
        text = (Path(run_dir) / LOCK_NAME).read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def _open_lock_file(run_dir: Path) -> int:
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        return os.open(run_dir / LOCK_NAME, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    except FileExistsError:
        raise ValueError(f"RUN_DIR {run_dir} is an existing file, not a directory (--out)") from None
    except OSError as exc:
        raise ValueError(f"cannot create RUN_DIR {run_dir}: {exc.strerror or exc} (--out)") from None


def _holder_pid(fd: int) -> int | None:
    # The winner writes its PID right after it locks; a loser racing it may read an empty file for an instant.
    for _ in range(20):
        os.lseek(fd, 0, os.SEEK_SET)
        text = os.read(fd, 32).decode(errors="replace").strip()
        if text.isdigit():
            return int(text)
        time.sleep(0.05)
    return None


@contextmanager
def run_dir_lock(run_dir: str | os.PathLike[str]) -> Iterator[Path]:
    """Hold ``run_dir``'s exclusive lock for the ``with`` block (non-blocking: refuse at once if held).

    Creates ``run_dir`` (and its parents) if needed, as the lock file has to live in it; nothing else is
    written. Yields the RUN_DIR as a ``Path``.

    :raises RunDirLocked: another process holds the lock; the message names its PID.
    :raises ValueError: ``run_dir`` is a file, or cannot be created.
    """
    path = Path(run_dir)
    if path.exists() and not path.is_dir():
        raise ValueError(f"RUN_DIR {path} is an existing file, not a directory (--out)")
    fd = _open_lock_file(path)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise
            raise RunDirLocked(path, _holder_pid(fd)) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        try:
            yield path
        finally:
            # Unlocked before the close below would drop it anyway, so that the PID is cleared only by a holder.
            os.ftruncate(fd, 0)
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)
