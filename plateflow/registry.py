"""Where block types come from: the built-in library, a graph's `imports:`, installed packages.

A type name resolves, in this order, to a class already registered (built-in or imported by a
graph), to a built-in module (`plateflow.blocks.BUILTIN`, imported on first use), or to an entry
point of the `plateflow.blocks` group (`name = "package.module:Class"` in the package's
pyproject, loaded on first use). A name taken twice is an error naming both origins, never a
silent override.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from functools import cache
from importlib import metadata
from pathlib import Path

from .blocks import BUILTIN
from .blocks.core import ORIGIN, REGISTRY, Block, RegistrationError, _origins, register

ENTRY_POINT_GROUP = "plateflow.blocks"


class ImportFailed(Exception):
    """A module named by `imports:` or an entry point that did not import; the message says why."""


def _under(origin: str, load):
    """Run `load()` with `origin` as the origin of every block type it registers."""
    _origins.append(origin)
    try:
        return load()
    except RegistrationError as e:
        raise ImportFailed(str(e)) from None
    except Exception as e:  # a user's module may raise anything while it imports
        raise ImportFailed(f"{type(e).__name__}: {e}") from None
    finally:
        _origins.pop()


def local_file(item: str, base: Path) -> Path | None:
    """The .py file an `imports:` entry names (relative to `base`), or None for a module name."""
    if item.endswith(".py") or "/" in item or "\\" in item:
        return (base / item).resolve()
    return None


def import_module(item: str, base: Path) -> str:
    """Import one `imports:` entry: a dotted module on sys.path, or a .py file relative to `base`
    (the graph file's folder). Returns the module's name; raises ImportFailed."""
    path = local_file(item, base)
    if path is not None:
        try:
            source = path.read_bytes()
        except OSError:
            raise ImportFailed(f"no such file: {path}") from None
        # a module per content: the same file (or a copy of it, a study task's) is one module
        # however often it is imported; an edited one is a new module, whose classes replace the
        # old version's (blocks.core.register)
        name = f"plateflow_local.{path.stem}_{hashlib.sha1(source).hexdigest()[:12]}"
        if name in sys.modules:  # imported before: its types are this graph's again (another version may have them)
            module = sys.modules[name]
            again = [c for c in vars(module).values()
                     if isinstance(c, type) and issubclass(c, Block) and c.__module__ == name and "type_name" in vars(c)]
            _under(f"file {item}", lambda: [register(c.type_name)(c) for c in again])
            return name
        spec = importlib.util.spec_from_file_location(name, path)

        def load():
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module
            try:
                spec.loader.exec_module(module)
            except BaseException:
                del sys.modules[name]
                raise
            return module

        _under(f"file {item}", load)
        return name
    if item in sys.modules:
        return item
    _under(f"module {item}", lambda: importlib.import_module(item))
    return item


@cache
def entry_points() -> dict[str, metadata.EntryPoint]:
    """The `plateflow.blocks` entry points of every installed distribution, by type name."""
    found: dict[str, metadata.EntryPoint] = {}
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(ep.name, ep)
    return found


def _ep_origin(ep: metadata.EntryPoint) -> str:
    dist = getattr(ep, "dist", None)
    return f"package {dist.name if dist is not None else '?'} ({ep.name} = {ep.value})"


def block_class(type_name: str) -> type[Block] | None:
    """The class behind a YAML type name, importing its module on first use; None if unknown.
    Raises ImportFailed when the module that should define it fails, or the name is taken twice."""
    ep = entry_points().get(type_name)
    if type_name in BUILTIN and ep is not None:
        raise ImportFailed(f"block type {type_name!r} registered twice: by plateflow and by {_ep_origin(ep)}")
    cls = REGISTRY.get(type_name)
    if cls is not None:
        if ep is not None and ORIGIN[type_name] != _ep_origin(ep):
            raise ImportFailed(f"block type {type_name!r} registered twice: by {ORIGIN[type_name]} "
                               f"and by {_ep_origin(ep)}")
        return cls
    if type_name in BUILTIN:
        importlib.import_module(f"{__package__}.blocks.{BUILTIN[type_name]}")
        return REGISTRY[type_name]
    if ep is not None:
        _under(_ep_origin(ep), ep.load)
        if type_name not in REGISTRY:
            raise ImportFailed(f"{_ep_origin(ep)} loaded, but it registers no block type {type_name!r} "
                               f"(decorate the class with @plateflow.register({type_name!r}))")
        return REGISTRY[type_name]
    return None


def known_types() -> list[str]:
    """Every type name that can be resolved, without importing anything."""
    return sorted(set(BUILTIN) | set(REGISTRY) | set(entry_points()))


def all_types() -> tuple[dict[str, type[Block]], list[str]]:
    """Every block type with its class (importing every module), and the problems met."""
    found, problems = {}, []
    for name in known_types():
        try:
            cls = block_class(name)
        except ImportFailed as e:
            problems.append(f"{name}: {e}")
            continue
        if cls is not None:
            found[name] = cls
    return found, problems


def origin(type_name: str) -> str:
    """Where a registered type came from: plateflow, a module, a file or a package."""
    return ORIGIN.get(type_name, "?")
