"""The infos of one VecEnv step, a list of one dict per sub-env built when first read (issue 16).

A stable-baselines3 ``VecEnv`` returns one info dict per sub-env each step; at B = 1024 episodes × 6 agents that is
6 144 fresh dicts, ≈ 0.4–0.6 ms a step on this machine — a fifth of the whole step of
:class:`etc_marl.envs.sb3.SharedPolicyVecEnv` — while only the entries of ended episodes carry anything
(``terminal_observation``, ``TimeLimit.truncated`` and the episode's figures). :class:`StepInfos` holds those and
the length, and builds the list (an empty dict for every other entry) the first time anything but its length is
read: indexing, iterating, slicing, ``list(infos)``, ``==``, … then see the very list the eager form returned
(every entry its own writeable dict). A loop that never reads the infos (a benchmark, a custom collector) pays
nothing; SB3's ``collect_rollouts``, which iterates them every step, pays what it paid before.

It is a :class:`collections.UserList`, not a ``list``: every list method goes through ``data``, which is what
makes the deferral possible (a ``list`` subclass's items are read by C code directly).
"""

from __future__ import annotations

from collections import UserList
from typing import Any

__all__ = ["StepInfos"]


class StepInfos(UserList):
    """``num_envs`` info dicts, those of ``ended`` (entry → its dict) given, the others empty, built at first use.

    ``StepInfos(size=n, ended={k: info, ...})``; ``StepInfos(iterable)`` is an already built one (what UserList's
    slices, ``copy()`` and ``+`` construct).
    """

    def __init__(self, initlist=None, *, size: int = 0, ended: dict[int, dict[str, Any]] | None = None):
        if initlist is not None:
            self._data: list[dict[str, Any]] | None = list(initlist)
            self._size = len(self._data)
            self._ended: dict[int, dict[str, Any]] = {}
            return
        if isinstance(size, bool) or not isinstance(size, int) or size < 0:
            raise ValueError(f"size: got {size!r}, expected an integer >= 0")
        ended = dict(ended or {})
        bad = [k for k in ended if not 0 <= k < size]
        if bad:
            raise ValueError(f"ended: entries {bad} outside [0, {size})")
        self._data = None
        self._size = size
        self._ended = ended

    @property
    def data(self) -> list[dict[str, Any]]:
        """The list itself (built on first access: an empty dict for each entry not in ``ended``)."""
        if self._data is None:
            data: list[dict[str, Any]] = [{} for _ in range(self._size)]
            for k, info in self._ended.items():
                data[k] = info
            self._data, self._ended = data, {}
        return self._data

    @data.setter
    def data(self, value: list[dict[str, Any]]) -> None:  # UserList's in-place operators assign it
        self._data = value
        self._ended = {}

    @property
    def built(self) -> bool:
        """Whether the list has been built (read by anything but ``len``)."""
        return self._data is not None

    def __len__(self) -> int:
        return self._size if self._data is None else len(self._data)
