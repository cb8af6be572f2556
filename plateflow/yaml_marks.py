"""A PyYAML loader that keeps line numbers, rejects duplicate keys and bounds its input.

Mappings load as MarkedDict (dict + `line` of the mapping and `key_lines` per key), sequences
as MarkedList (list + `line` and `item_lines`). Scalars stay plain Python values. Limits: nesting
at most MAX_DEPTH levels, at most MAX_ALIASES aliases (`*name`) in a file, and at most
MAX_EXPANDED nodes once every alias is expanded (ten nested levels of ten aliases stay within
the alias count and would expand to 10^10), so neither a deep document nor an alias bomb
("billion laughs") can take the loader's stack, time or memory.
"""

from __future__ import annotations

import copy
import re

import yaml


class MarkedDict(dict):
    line: int = 0
    key_lines: dict

    def line_of(self, key) -> int:
        return self.key_lines.get(key, self.line)


class MarkedList(list):
    line: int = 0
    item_lines: list

    def line_of(self, i: int) -> int:
        return self.item_lines[i] if i < len(self.item_lines) else self.line


class DuplicateKey(yaml.MarkedYAMLError):
    def __init__(self, key, first_line: int, mark):
        super().__init__(None, None, f"duplicate key {key!r} (first on line {first_line})", mark)
        self.key = key
        self.first_line = first_line


MAX_DEPTH = 64
MAX_ALIASES = 100
MAX_EXPANDED = 1_000_000  # scalars, sequences and mappings, counted as if every alias were copied


class TooLarge(yaml.MarkedYAMLError):
    """A document past one of the limits; `problem` says which."""


class MarkedLoader(yaml.SafeLoader):
    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0
        self._aliases = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                raise TooLarge(None, None, f"more than {MAX_ALIASES} YAML aliases (a graph file needs few; "
                               "this looks like an alias bomb)", self.peek_event().start_mark)
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise TooLarge(None, None, f"YAML nested deeper than {MAX_DEPTH} levels", self.peek_event().start_mark)
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_document(self, node):
        size = _expanded_size(node, {})
        if size > MAX_EXPANDED:
            raise TooLarge(None, None, f"more than {MAX_EXPANDED} YAML nodes once its aliases are expanded (this "
                           "looks like an alias bomb)", node.start_mark)
        return super().construct_document(node)

    def construct_mapping(self, node, deep=False):
        self.flatten_mapping(node)
        out = MarkedDict()
        out.line = node.start_mark.line + 1
        out.key_lines = {}
        for key_node, value_node in node.value:
            key = self.construct_object(key_node, deep=True)
            if key in out:
                raise DuplicateKey(key, out.key_lines[key], key_node.start_mark)
            out[key] = self.construct_object(value_node, deep=True)
            out.key_lines[key] = key_node.start_mark.line + 1
        return out

    def construct_sequence(self, node, deep=False):
        out = MarkedList(self.construct_object(child, deep=True) for child in node.value)
        out.line = node.start_mark.line + 1
        out.item_lines = [child.start_mark.line + 1 for child in node.value]
        return out


def _expanded_size(node, memo: dict) -> int:
    """Nodes under `node` with every alias copied out: a shared node counts each time it is
    used, but is measured once (memo); the count stops growing past MAX_EXPANDED + 1."""
    known = memo.get(id(node))
    if known is not None:
        return known
    size = 1
    if isinstance(node, yaml.SequenceNode):
        for child in node.value:
            size = min(size + _expanded_size(child, memo), MAX_EXPANDED + 1)
    elif isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            size = min(size + _expanded_size(k, memo) + _expanded_size(v, memo), MAX_EXPANDED + 1)
    memo[id(node)] = size
    return size


MarkedLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, MarkedLoader.construct_mapping)
MarkedLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, MarkedLoader.construct_sequence)


# YAML 1.2 floats without a dot (1e-3, 2E6), which PyYAML's 1.1 rules read as strings
MarkedLoader.add_implicit_resolver("tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9]+(?:\.[0-9]*)?[eE][-+]?[0-9]+$"),
                                   list("-+0123456789"))


_parsed: dict[str, object] = {}  # text -> its document, for files read again in one process (at most 64)


def load(text: str):
    """Parse YAML text; raises yaml.YAMLError (with a problem_mark) on malformed input. A text
    parsed before in this process is not parsed again: its document is copied (analysis and
    studies load one graph many times; the pure-Python parser takes milliseconds a file)."""
    doc = _parsed.get(text)
    if doc is None:
        doc = yaml.load(text, Loader=MarkedLoader)
        if len(_parsed) >= 64:
            _parsed.clear()
        _parsed[text] = doc
    return copy.deepcopy(doc)


def load_file(path, error: type[Exception]):
    """The marked document of a YAML file; `error` (an exception class) with one located line
    (FILE: cannot read, FILE:LINE: KEY: duplicate key, FILE:LINE: not YAML) otherwise."""
    try:
        return load(open(path).read())
    except OSError as e:
        raise error(f"{path}: cannot read: {e.strerror or e}") from None
    except DuplicateKey as e:
        raise error(f"{path}:{e.problem_mark.line + 1}: {e.key}: duplicate key (first on line {e.first_line})") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        raise error(f"{path}:{mark.line + 1 if mark else 0}: not YAML: {getattr(e, 'problem', None) or e}") from None
