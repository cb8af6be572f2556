"""A PyYAML loader that keeps line numbers and rejects duplicate keys.

Mappings load as MarkedDict (dict + `line` of the mapping and `key_lines` per key), sequences
as MarkedList (list + `line` and `item_lines`). Scalars stay plain Python values.
"""

from __future__ import annotations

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


class MarkedLoader(yaml.SafeLoader):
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


MarkedLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, MarkedLoader.construct_mapping)
MarkedLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, MarkedLoader.construct_sequence)


def load(text: str):
    """Parse YAML text; raises yaml.YAMLError (with a problem_mark) on malformed input."""
    return yaml.load(text, Loader=MarkedLoader)
