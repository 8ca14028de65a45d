"""Every config field as a command-line flag, with its docstring as help, its default left to the profile.

:func:`flags_class` turns a config dataclass (:class:`~crl_bench.profiles.PretrainConfig`,
:class:`~crl_bench.profiles.DownstreamConfig`) into a dataclass of the same fields, each optional
with default ``None`` ("the profile's value") and the field's docstring as its help, so tyro makes a
flag of each (``crl-bench pretrain --min-steps-per-house 0``, ``crl-bench run --downstream.lr 1e-4``)
without writing any default a second time. :func:`set_fields` picks the flags a user gave;
:func:`differences` compares a config with one saved as JSON.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import json
import textwrap
import typing
from typing import Annotated

import tyro


@functools.cache
def field_docs(cls) -> dict[str, str]:
    """``{field: docstring}`` of a dataclass and its bases (the string literal under each field;
    a subclass's docstring wins)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        body = ast.parse(textwrap.dedent(inspect.getsource(klass))).body[0].body
        for a, b in zip(body, body[1:]):
            if (isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name) and isinstance(b, ast.Expr)
                    and isinstance(b.value, ast.Constant) and isinstance(b.value.value, str)):
                docs[a.target.id] = " ".join(b.value.value.split())
    return docs


@functools.cache
def flags_class(cls, exclude: tuple[str, ...] = ()) -> type:
    """A frozen dataclass of ``cls``'s command-line settable fields (not ``exclude``), each
    ``T | None = None`` with the field's docstring as help."""
    docs, hints = field_docs(cls), typing.get_type_hints(cls)
    fields = []
    for f in dataclasses.fields(cls):
        t = hints[f.name]
        if f.name in exclude or t is dict or typing.get_origin(t) is dict:
            continue
        help_text = (docs.get(f.name, "") + " Unset: the profile's value.").strip()
        fields.append((f.name, Annotated[t | None, tyro.conf.arg(help=help_text)], dataclasses.field(default=None)))
    return dataclasses.make_dataclass(f"{cls.__name__}Flags", fields, frozen=True)


def bool_flags(cls, prefix: str = "") -> set[str]:
    """The ``--flag`` names of a :func:`flags_class`'s bool fields (with ``prefix.``)."""
    hints = typing.get_type_hints(cls, include_extras=False)
    return {f"--{prefix + '.' if prefix else ''}{f.name.replace('_', '-')}" for f in dataclasses.fields(cls)
            if hints[f.name] == bool | None}


def expand_bool_flags(argv: list[str], names: set[str]) -> list[str]:
    """Let an optional bool field be given as a switch: ``--wandb`` -> ``--wandb True`` and
    ``--no-wandb`` -> ``--wandb False`` (tyro wants a value for a ``bool | None`` flag)."""
    out = []
    for i, a in enumerate(argv):
        neg = "--" + a[len("--no-"):] if a.startswith("--no-") else None
        if neg in names:
            out += [neg, "False"]
        elif a in names and (i + 1 == len(argv) or argv[i + 1].startswith("--")):
            out += [a, "True"]
        else:
            out.append(a)
    return out


def set_fields(flags) -> dict:
    """The fields a user set (not None) of a :func:`flags_class` instance."""
    return {k: v for k, v in dataclasses.asdict(flags).items() if v is not None}


def differences(config, recorded: dict) -> list[str]:
    """The fields of the config dataclass ``config`` whose value in ``recorded`` (the config saved
    as JSON) differs from this one's, in field order. A field missing there (saved before it
    existed) counts as its default; values compare as JSON (a tuple equals the list it was saved as)."""
    def as_json(value):
        return json.loads(json.dumps(value, default=str))

    fields = dataclasses.fields(config)
    defaults = as_json({f.name: f.default if f.default is not dataclasses.MISSING else f.default_factory()
                        for f in fields})
    now = as_json(dataclasses.asdict(config))
    return [f.name for f in fields if recorded.get(f.name, defaults[f.name]) != now[f.name]]
