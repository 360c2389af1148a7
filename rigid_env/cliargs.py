"""Command-line options generated from the config dataclasses (argparse, no extra dependency).

Each field of a config dataclass becomes ``--field-name`` with its type, its default, and its
attribute docstring as help, so ``rigid-env <command> --help`` documents every default in the
one place where it is defined (:mod:`rigid_env.core.config`).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import itertools
import json
import textwrap
import types
import typing
from typing import Any, Literal, TypeVar, get_args, get_origin

__all__ = ["add_dataclass_options", "dataclass_from_options", "field_docs"]

T = TypeVar("T")


def field_docs(cls: type) -> dict[str, str]:
    """Attribute docstrings (the string literal after each field) of a dataclass."""
    src = textwrap.dedent(inspect.getsource(cls))
    body = ast.parse(src).body[0]
    assert isinstance(body, ast.ClassDef)
    docs: dict[str, str] = {}
    stmts = body.body
    for a, b in itertools.pairwise(stmts):
        if (
            isinstance(a, ast.AnnAssign)
            and isinstance(a.target, ast.Name)
            and isinstance(b, ast.Expr)
            and isinstance(b.value, ast.Constant)
            and isinstance(b.value.value, str)
        ):
            docs[a.target.id] = " ".join(b.value.value.split())
    return docs


def _parser_for(tp: Any, name: str) -> tuple[Any, dict[str, Any]]:
    """argparse ``type`` and extra keywords for a field annotation."""
    origin, args = get_origin(tp), get_args(tp)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        conv, kw = _parser_for(inner[0], name)

        def opt(s: str) -> Any:
            return None if s.lower() in ("none", "null") else conv(s)

        return opt, kw
    if origin is Literal:
        return str, {"choices": list(args)}
    if tp is bool:

        def to_bool(s: str) -> bool:
            if s.lower() in ("1", "true", "yes", "on"):
                return True
            if s.lower() in ("0", "false", "no", "off"):
                return False
            raise argparse.ArgumentTypeError(f"--{name} must be true or false, got {s!r}")

        return to_bool, {"metavar": "{true,false}"}
    if tp in (int, float, str):
        return tp, {}

    # tuples and other structured values: JSON, e.g. --start-positions-m '[[0, 0], [5, 0]]'
    def from_json(s: str) -> Any:
        try:
            v = json.loads(s)
        except json.JSONDecodeError as exc:
            raise argparse.ArgumentTypeError(f"--{name} must be JSON, got {s!r}") from exc
        return _tuplify(v)

    return from_json, {"metavar": "JSON"}


def _tuplify(v: Any) -> Any:
    return tuple(_tuplify(x) for x in v) if isinstance(v, list) else v


def add_dataclass_options(
    parser: argparse.ArgumentParser, cls: type, *, prefix: str = "", title: str | None = None
) -> None:
    """Add one option per field of ``cls``; defaults stay unset so only given fields apply."""
    group = parser.add_argument_group(title or cls.__name__)
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        flag = "--" + (prefix + f.name).replace("_", "-")
        conv, kw = _parser_for(hints[f.name], flag[2:])
        default = f.default if f.default is not dataclasses.MISSING else None
        group.add_argument(
            flag,
            dest=prefix + f.name,
            type=conv,
            default=argparse.SUPPRESS,
            help=f"{docs.get(f.name, '')} (default: {default!r})",
            **kw,
        )


def given_options(cls: type, ns: argparse.Namespace, *, prefix: str = "") -> dict[str, Any]:
    """The fields of ``cls`` whose options (:func:`add_dataclass_options`) were given."""
    return {
        f.name: getattr(ns, prefix + f.name)
        for f in dataclasses.fields(cls)
        if hasattr(ns, prefix + f.name)
    }


def dataclass_from_options(cls: type[T], ns: argparse.Namespace, *, prefix: str = "") -> T:
    """Build ``cls`` from the options of :func:`add_dataclass_options` that were given."""
    return cls(**given_options(cls, ns, prefix=prefix))
