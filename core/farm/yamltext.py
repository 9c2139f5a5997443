"""
YAML text of plain data, without PyYAML
=======================================

The job bundle is written by the ``kasumi`` CLI and by Blender's own Python
(the *Export farm job...* button), which has no PyYAML; its data are dicts,
lists, strings, numbers and booleans only, so a small block-style emitter does:
every string is a double-quoted JSON string (a valid YAML scalar), a string
with line breaks a literal block (``|``, indented).

>>> print(dump({"a": [1, "x"], "b": {"c": True}}), end="")
a:
- 1
- "x"
b:
  c: true
"""

from __future__ import annotations

import json

__all__ = ["dump"]


def _scalar(v: object) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return json.dumps(v, allow_nan=False)
    return json.dumps(str(v))


def _block(text: str, indent: int) -> list[str]:
    pad = " " * (indent + 2)
    keep = "|+" if text.endswith("\n\n") else "|" if text.endswith("\n") else "|-"
    return [keep] + [(pad + ln) if ln else "" for ln in text.rstrip("\n").split("\n")]


def _lines(obj: object, indent: int) -> list[str]:
    pad = " " * indent
    out: list[str] = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            out += _item(f"{pad}{json.dumps(str(k)) if not str(k).replace('_', '').isalnum() else k}:", v, indent)
    elif isinstance(obj, list):
        for v in obj:
            if isinstance(v, dict) and v:
                first, *rest = _lines(v, indent + 2)
                out += [f"{pad}- {first.lstrip()}", *rest]
            elif isinstance(v, list) and v:
                out += [f"{pad}-", *_lines(v, indent + 2)]
            else:
                out += _item(f"{pad}-", v, indent)
    return out


def _item(head: str, v: object, indent: int) -> list[str]:
    if isinstance(v, dict) and v:
        return [head, *_lines(v, indent + 2)]
    if isinstance(v, list) and v:
        return [head, *_lines(v, indent)]
    if isinstance(v, (dict, list)):
        return [f"{head} {'{}' if isinstance(v, dict) else '[]'}"]
    if isinstance(v, str) and "\n" in v:
        first, *rest = _block(v, indent)
        return [f"{head} {first}", *rest]
    return [f"{head} {_scalar(v)}"]


def dump(obj: object) -> str:
    """Block-style YAML of ``obj`` (dicts, lists, str, int, float, bool, None)."""
    return "\n".join(_lines(obj, 0)) + "\n"
