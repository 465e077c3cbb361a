"""SIGTERM/SIGINT as a stop request, shared by the trainer and the sweep runner."""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["stop_on_signals"]


@contextmanager
def stop_on_signals(action: str) -> Iterator[dict[str, str | None]]:
    """Turn the first SIGTERM/SIGINT into a stop request (``flag["signal"]`` names it, and ``action`` says what
    happens next); a second one interrupts at once with ``KeyboardInterrupt``."""
    flag: dict[str, str | None] = {"signal": None}
    if threading.current_thread() is not threading.main_thread():
        yield flag  # signal handlers can only be installed from the main thread
        return

    def handler(signum: int, frame: Any) -> None:
        if flag["signal"] is not None:
            raise KeyboardInterrupt
        flag["signal"] = signal.Signals(signum).name
        print(f"\ntolman: {flag['signal']} received; {action}", file=sys.stderr, flush=True)

    previous = {s: signal.signal(s, handler) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield flag
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
