"""One loader for the ``module:attr`` references a user writes: recipe classes (``features_extractor_class``),
``--potential`` / ``--success`` functions, ``tolman evaluate --policy`` factories and env entry points.

A reference is ``package.module:attr`` or ``path/to/file.py:attr``; ``attr`` may be dotted (``Class.method``).
Each caller checks what it needs of the object (a class, a callable of some arity) and names its own argument.
"""

from __future__ import annotations

import importlib
import importlib.util
import re
import sys
from pathlib import Path
from typing import Any

__all__ = ["import_reference", "one_line"]


def one_line(exc: BaseException) -> str:
    """``"TypeName: message"`` with the message's lines joined: an error that fits a one-line CLI message."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _import_file(path_text: str, fail: Any) -> Any:
    path = Path(path_text)
    if not path.is_file():
        raise fail(f"no such file {path_text}")
    name = f"tolman_user_{re.sub(r'[^0-9a-zA-Z_]', '_', str(path.resolve().with_suffix('')))}"
    if name in sys.modules:  # imported once per process, as a package module would be
        return sys.modules[name]
    loader_spec = importlib.util.spec_from_file_location(name, path)
    if loader_spec is None or loader_spec.loader is None:
        raise fail(f"cannot import {path_text}")
    module = importlib.util.module_from_spec(loader_spec)
    sys.modules[name] = module  # dataclasses and pickling look their module up here
    try:
        loader_spec.loader.exec_module(module)
    except Exception as exc:
        sys.modules.pop(name, None)
        raise fail(f"importing {path_text} raised {one_line(exc)}") from exc
    return module


def import_reference(spec: Any, label: str, *, example: str = "package.module:attr") -> Any:
    """The object ``spec`` names (see the module docstring).

    :param label: the argument's name, first in every message (``--potential``, ``class reference``...).
    :param example: the shape shown when ``spec`` is malformed.
    :raises ValueError: ``"{label} {spec}: ..."``: malformed, a module that does not import (or raises while
        importing), a missing file, a missing attribute.
    """
    def fail(what: str) -> ValueError:
        return ValueError(f"{label} {spec}: {what}")

    module_name, _, attr = spec.rpartition(":") if isinstance(spec, str) else ("", "", "")
    if not module_name or not attr or not all(attr.split(".")):
        raise ValueError(f"{label} must look like '{example}' (a file: 'path/to/file.py:attr'), got {spec!r}")
    if module_name.endswith(".py"):
        module = _import_file(module_name, fail)
    else:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            raise fail(f"cannot import module {module_name!r} ({exc})") from None
        except Exception as exc:
            raise fail(f"importing {module_name} raised {one_line(exc)}") from exc
    target: Any = module
    for part in attr.split("."):
        if not hasattr(target, part):
            raise fail(f"{module_name} has no attribute {attr!r}")
        target = getattr(target, part)
    return target
