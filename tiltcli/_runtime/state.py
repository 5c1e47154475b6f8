"""The process's own state, kept in the runtime room: the one place tiltcli holds
module-level mutable state (``tests/test_layers.py`` holds every other module to none).

- :data:`FLAGS`: how this process was started and what it must do when it ends (the CLI's
  lean matplotlib import; a rerun stream given up, after which the process must end with
  ``os._exit``);
- :func:`memo`: named, bounded in-memory memos of derived results (the trims), cleared
  together by :func:`clear_memos` (tests, or a long-lived process that wants the memory).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Any


@dataclass
class Flags:
    """Process-wide switches (set once, read later)."""

    #: import matplotlib without its per-artist property docstrings (a CLI process)
    lean_matplotlib: bool = False
    #: a rerun ``connect`` sink was given up while rerun still held the stream
    rerun_stalled: bool = False


FLAGS = Flags()


class BoundedMemo:
    """A least-recently-used mapping of at most ``max_entries`` entries."""

    def __init__(self, max_entries: int) -> None:
        self.max_entries = max_entries
        self._entries: OrderedDict[Any, Any] = OrderedDict()

    def get(self, key: Any) -> Any:
        """The value stored for ``key`` (now the most recently used), or None."""
        if key not in self._entries:
            return None
        self._entries.move_to_end(key)
        return self._entries[key]

    def put(self, key: Any, value: Any) -> None:
        """Store ``value``; the least recently used entry goes when over the bound."""
        self._entries[key] = value
        self._entries.move_to_end(key)
        while len(self._entries) > self.max_entries:
            self._entries.popitem(last=False)

    def clear(self) -> None:
        self._entries.clear()

    def __len__(self) -> int:
        return len(self._entries)


_MEMOS: dict[str, BoundedMemo] = {}


def memo(name: str, max_entries: int = 256) -> BoundedMemo:
    """The process's memo ``name`` (made on first use, bounded to ``max_entries``)."""
    if name not in _MEMOS:
        _MEMOS[name] = BoundedMemo(max_entries)
    return _MEMOS[name]


def clear_memos() -> None:
    """Forget every memo's entries (a new process, as far as memos go)."""
    for m in _MEMOS.values():
        m.clear()
