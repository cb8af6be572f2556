"""A block's attributes that output() or update() read before anything sets them: found at load.

A block keeps its state as attributes that reset() sets, each run (blocks/core.py). One that
update() reads and only update() itself sets (`y = self.y_prev ...; self.y_prev = y`) works from
the second tick and fails on the first, in the run, not in `check`. Read from the source of
output(), update() and the methods of the block they call (self.helper(...)), an attribute is
unset when its first use in a method is a read (an augmented assignment reads first), the
instance lacks it once setup() and reset() have run, and neither configure() nor activate()
(which run before the first tick) assigns it. Methods whose source cannot be read (compiled,
made at run time) are not looked into.
"""

from __future__ import annotations

import ast
import inspect
import textwrap
from functools import cache

LIFECYCLE = ("configure", "activate")  # run after construction and before the first tick


def _tree(fn) -> ast.AST | None:
    try:
        return ast.parse(textwrap.dedent(inspect.getsource(fn)))
    except (OSError, TypeError, SyntaxError):
        return None


def _uses(fn) -> tuple[tuple[str, bool], ...]:
    """(attribute of self, whether its use is a read) in source order, and the methods called on self."""
    tree = _tree(fn)
    if tree is None:
        return ()
    aug = {id(n.target) for n in ast.walk(tree) if isinstance(n, ast.AugAssign)}
    found = [n for n in ast.walk(tree) if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name)
             and n.value.id == "self"]
    found.sort(key=lambda n: (n.lineno, n.col_offset))
    return tuple((n.attr, isinstance(n.ctx, ast.Load) or id(n) in aug) for n in found)


@cache
def _first_reads(cls, fn) -> frozenset:
    """The attributes whose first use in fn, or in a method of cls that fn calls on self, is a read."""
    reads, seen, todo = set(), set(), [fn]
    while todo:
        f = todo.pop()
        if f in seen:
            continue
        seen.add(f)
        first = {}
        for name, read in _uses(f):
            first.setdefault(name, read)
            member = inspect.getattr_static(cls, name, None)
            if inspect.isfunction(member):
                todo.append(member)
        reads.update(n for n, read in first.items() if read)
    return frozenset(reads)


@cache
def _assigned(cls) -> frozenset:
    """The attributes that cls's configure() and activate() assign."""
    out = set()
    for name in LIFECYCLE:
        fn = inspect.getattr_static(cls, name, None)
        if inspect.isfunction(fn):
            out.update(n for n, read in _uses(fn) if not read)
    return frozenset(out)


def unset_reads(block) -> list[tuple[str, str]]:
    """(method, attribute) for each attribute output() or update() reads that nothing sets
    before the first tick (the module docstring)."""
    cls = type(block)
    out = []
    for method in ("output", "update"):
        bound = getattr(block, method, None)
        fn = getattr(bound, "__func__", None)
        if fn is None or not inspect.isfunction(fn):
            continue
        for name in sorted(_first_reads(cls, fn)):
            if not hasattr(block, name) and name not in _assigned(cls):
                out.append((method, name))
    return out
