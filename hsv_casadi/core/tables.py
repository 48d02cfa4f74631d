"""Frozen dataclasses to and from TOML tables: the one codec of the study files.

A table is read *onto* an instance (:func:`overlay`): each key names a field, its value replaces
that field's value, and a field left out keeps the instance's.  The field's current value is the
template of the type: a nested dataclass takes a sub-table, a float takes any number (not a
boolean), an int an integer, a tuple an array (nested arrays for nested tuples).  Every check of the
values themselves (ranges, choices, consistency) is the dataclass's own ``__post_init__``, so the
file and the Python API accept exactly the same things.

:func:`dump` writes the TOML text of nested dicts with a comment over each key (``tomllib`` reads
it back to the same values: floats are written with ``repr``, which round-trips every double).
"""
from __future__ import annotations

import dataclasses
import json
import math
from typing import Any, Callable, Mapping, Optional

from .errors import HsvError, InputRangeError
from .validation import SamplingError, did_you_mean


class StudyFileError(HsvError, ValueError):
    """A study file or table that cannot be read as asked (unknown key, wrong type, value out of range)."""


suggest = did_you_mean  # the hint of every unknown key and name (core/validation.py)


def check_keys(table: Mapping, valid, where: str) -> None:
    """Refuse the first key of ``table`` that is not in ``valid``, naming the nearest valid one."""
    valid = list(valid)
    for key in table:
        if key not in valid:
            raise StudyFileError(f"{where}: unknown key {key!r}{suggest(key, valid)}; valid keys: {', '.join(valid)}")


def _type_name(value) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "an array",
            dict: "a table"}.get(type(value), type(value).__name__)


def convert(template, value, where: str):
    """``value`` (as tomllib returns it) in the type of ``template`` (the field's current value)."""
    if dataclasses.is_dataclass(template):
        if not isinstance(value, dict):
            raise StudyFileError(f"{where}: expected a table, got {_type_name(value)}")
        return overlay(template, value, where)
    if isinstance(template, bool):
        if not isinstance(value, bool):
            raise StudyFileError(f"{where}: expected true or false, got {_type_name(value)} {value!r}")
        return value
    if isinstance(template, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise StudyFileError(f"{where}: expected an integer, got {_type_name(value)} {value!r}")
        return value
    if isinstance(template, float) or template is None:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise StudyFileError(f"{where}: expected a number, got {_type_name(value)} {value!r}")
        return float(value)
    if isinstance(template, str):
        if not isinstance(value, str):
            raise StudyFileError(f"{where}: expected a string, got {_type_name(value)} {value!r}")
        return value
    if isinstance(template, tuple):
        if not isinstance(value, list):
            raise StudyFileError(f"{where}: expected an array, got {_type_name(value)} {value!r}")
        element = template[0] if template else 0.0
        return tuple(convert(element, v, f"{where}[{i}]") for i, v in enumerate(value))
    raise StudyFileError(f"{where}: this field cannot be set from a file")


def overlay(base, table: Mapping, where: str, skip: tuple = ()):
    """A copy of the frozen dataclass ``base`` with the fields ``table`` names set (see module docstring).

    Parameters
    ----------
    base : dataclass instance
        Supplies every value ``table`` leaves out and the type of every value it gives.
    table : mapping
        ``{field name: value}`` as ``tomllib`` returns it.
    where : str
        How messages name the table, e.g. ``"my.toml: [vehicle]"``.
    skip : tuple of str
        Fields that are not keys of this table (the caller maps them).
    """
    names = [f.name for f in dataclasses.fields(base) if f.name not in skip]
    check_keys(table, names, where)
    changes = {k: convert(getattr(base, k), v, f"{where} {k}") for k, v in table.items()}
    return construct(lambda: dataclasses.replace(base, **changes), where)


def construct(make: Callable, where: str):
    """``make()``, with the dataclass's own validation errors given the file's place."""
    try:
        return make()
    except SamplingError as err:  # kept apart: the command line names the flags that set dt and duration
        text = str(err)
        raise SamplingError(text if text.startswith(where) else f"{where}: {text}") from None
    except (InputRangeError, StudyFileError) as err:
        text = str(err)
        raise StudyFileError(text if text.startswith(where) else f"{where}: {text}") from None
    except (TypeError, KeyError, ValueError) as err:
        raise StudyFileError(f"{where}: {err}") from None


def to_table(obj, skip: tuple = ()) -> dict:
    """The fields of the dataclass ``obj`` as a TOML-ready dict (None values left out: TOML has no null)."""
    out = {}
    for f in dataclasses.fields(obj):
        if f.name in skip:
            continue
        value = _plain(getattr(obj, f.name))
        if value is not None:
            out[f.name] = value
    return out


def _plain(value):
    if dataclasses.is_dataclass(value):
        return to_table(value)
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):  # a NumPy scalar
        return value.item()
    return value


def field_comment(cls, name: str) -> Optional[str]:
    """``unit; valid range; source`` of a ``sourced()`` field of ``cls`` (None when it declares none)."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            parts = [f.metadata.get("unit") and f"unit {f.metadata['unit']}",
                     f.metadata.get("valid") is not None and f"valid {f.metadata['valid']}",
                     f.metadata.get("source") and str(f.metadata["source"])]
            text = "; ".join(p for p in parts if p)
            return text or None
    return None


def value_text(value) -> str:
    """One TOML value: ``repr`` for floats (exact), ``inf``/``nan``, JSON escapes for strings, arrays."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(value_text(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {value!r}")


def dump(document: Mapping[str, Any], comments: Optional[Callable[[tuple, str], Optional[str]]] = None,
         header: str = "") -> str:
    """TOML text of nested dicts; lists of dicts become arrays of tables.

    Parameters
    ----------
    document : mapping
        Top-level keys are tables (``{"vehicle": {...}, ...}``).
    comments : callable, optional
        ``comments(path, key)`` -> the comment written above ``key`` of the table at ``path``.
    header : str
        Comment lines written first.
    """
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]

    def table(path: tuple, body: Mapping, array: bool = False) -> None:
        if lines:
            lines.append("")
        lines.append(("[[" if array else "[") + ".".join(path) + ("]]" if array else "]"))
        subtables = []
        for key, value in body.items():
            if isinstance(value, dict) or (isinstance(value, list) and value and all(isinstance(v, dict) for v in value)):
                subtables.append((key, value))
                continue
            note = comments(path, key) if comments else None
            if note:
                lines.extend(f"# {n}" for n in note.splitlines())
            lines.append(f"{key} = {value_text(value)}")
        for key, value in subtables:
            if isinstance(value, dict):
                table(path + (key,), value)
            else:
                for item in value:
                    table(path + (key,), item, array=True)

    for name, body in document.items():
        table((name,), body)
    return "\n".join(lines) + "\n"
