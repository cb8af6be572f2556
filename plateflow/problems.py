"""Load-time problems: collected, sorted by line, printed as `file:line: name: what (expected)`."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, order=True)
class Where:
    """A place in a graph file (line 1-based; 0 when the value came from the command line)."""

    file: str
    line: int = 0

    def __str__(self):
        return f"{self.file}:{self.line}" if self.line else self.file


@dataclass(frozen=True, order=True)
class Problem:
    where: Where
    name: str
    message: str

    def __str__(self):
        return f"{self.where}: {self.name}: {self.message}" if self.name else f"{self.where}: {self.message}"


class GraphError(Exception):
    """Every problem found while loading a graph, sorted by file and line."""

    def __init__(self, problems: list[Problem]):
        self.problems = sorted(set(problems))
        super().__init__("\n".join(map(str, self.problems)))


class BlockFailed(RuntimeError):
    """A block's own code raised during a run: one line naming the block, its type, the file and
    line in the block's own source where it raised, and the tick (the traceback stays chained)."""


class Problems(list):
    """A list of Problem with a shorthand to add one and to raise them all."""

    def add(self, where: Where, name: str, message: str) -> None:
        self.append(Problem(where, name, message))

    def raise_if_any(self) -> None:
        if self:
            raise GraphError(list(self))
