"""Configuration documents: reading and writing TOML, ``--set`` overrides, declarative field
validation and the range syntax, shared by scenario files and sweep files (floor 1)."""

from .fields import MAX_STEPS, Section, convert, field_table, steps
from .overrides import EXCLUSIVE_KEYS, apply_overrides, parse_value
from .ranges import is_range, parse_range
from .toml import MAX_DEPTH, check_depth, dumps, file_kind, parse_toml, read_text

__all__ = ["Section", "convert", "steps", "field_table", "MAX_STEPS", "apply_overrides",
           "parse_value", "EXCLUSIVE_KEYS", "parse_range", "is_range", "read_text",
           "parse_toml", "check_depth", "dumps", "file_kind", "MAX_DEPTH"]
