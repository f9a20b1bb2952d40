"""The one configuration base: a validated pydantic section and its YAML loader.

Every configuration file of the testbed (world, mapper, planning and scenario files, and
the sweep, training and dataset files built on them) is a tree of :class:`Section`
models read by :func:`load_yaml`. Errors have one format, one line per problem::

    path/to/file.yaml: key.path: message (got value)

Files come from elsewhere and are untrusted: only regular files up to
:data:`MAX_CONFIG_BYTES` are read, YAML is parsed with ``safe_load`` (no Python tags),
quoted values are cut to about :data:`MAX_VALUE_CHARS` characters and at most
:data:`MAX_ERRORS` problems are listed, so a YAML alias bomb cannot make a huge message.

This module sits in :mod:`offroad.mapping`, the bottom layer that every other package
may import (it knows neither the simulator nor MuJoCo).
"""

from __future__ import annotations

import os
import reprlib
import stat
from pathlib import Path
from typing import Any, Self

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

MAX_CONFIG_BYTES = 16 * 1024 * 1024
"""Largest configuration file read, bytes (real configs are a few kB)."""
MAX_VALUE_CHARS = 200
"""Longest quoted value in an error message, characters."""
MAX_ERRORS = 10
"""Most problems listed in one error message; the rest are counted."""


class Section(BaseModel):
    """Base of every configuration section: unknown keys are errors, values are
    validated, and a section is immutable once built (``model_copy(update=...)``
    makes a changed copy)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    @classmethod
    def from_yaml(cls, path: str | os.PathLike) -> Self:
        """Load and validate a YAML file (an empty file gives the defaults).

        Raises:
            ValueError: naming the file, and the key path, message and value of each
                problem (see :func:`load_yaml`).
        """
        return load_yaml(cls, path)

    @classmethod
    def from_mapping(cls, data: Any, source: str = "<config>") -> Self:
        """Validate an already-parsed mapping; errors are prefixed with ``source``."""
        return validate_mapping(cls, data, source)


def short_repr(value: Any, limit: int = MAX_VALUE_CHARS) -> str:
    """``repr(value)`` cut to about ``limit`` characters, without ever building the full
    repr of a huge or deeply shared structure."""
    r = reprlib.Repr()
    r.maxlevel = 3
    r.maxlist = r.maxtuple = r.maxdict = r.maxset = 8
    r.maxstring = r.maxother = r.maxlong = limit
    text = r.repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def format_validation_error(exc: ValidationError, prefix: tuple = ()) -> str:
    """One clause per problem, ``key.path: message (got value)``, joined by ``"; "``.

    Args:
        exc: The pydantic error.
        prefix: Key path of the validated mapping inside its file (e.g. ``("world",)``).
    """
    errors = exc.errors(include_url=False)
    clauses = []
    for err in errors[:MAX_ERRORS]:
        loc = ".".join(str(p) for p in (*prefix, *err["loc"])) or "<root>"
        msg = err["msg"]
        if "input" in err and err["type"] not in ("missing",):
            msg += f" (got {short_repr(err['input'])})"
        clauses.append(f"{loc}: {msg}")
    if len(errors) > MAX_ERRORS:
        clauses.append(f"and {len(errors) - MAX_ERRORS} more")
    return "; ".join(clauses)


def read_yaml(path: str | os.PathLike, what: str = "config") -> dict:
    """Parse an untrusted YAML file into a mapping (an empty file is ``{}``).

    Args:
        path: The file.
        what: What the file is, for messages (``"config"``, ``"scenario"``, ...).

    Raises:
        FileNotFoundError: if there is no such file.
        ValueError: ``"<path>: cannot read <what>: ..."`` for a non-regular, oversized,
            unreadable or malformed file, ``"<path>: a <what> must be a mapping ..."``
            for a document that is not a mapping. The message never quotes the file.
    """
    path = Path(path)
    try:
        st = path.stat()
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such {what} file") from None
    except OSError as exc:
        raise ValueError(f"{path}: cannot read {what}: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"{path}: cannot read {what}: not a regular file")
    if st.st_size > MAX_CONFIG_BYTES:
        raise ValueError(
            f"{path}: cannot read {what}: {st.st_size} bytes, at most {MAX_CONFIG_BYTES}"
        )
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read {what}: {exc.strerror}") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ValueError(f"{path}: cannot read {what}: more than {MAX_CONFIG_BYTES} bytes")
    try:
        data = yaml.safe_load(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: cannot read {what}: not UTF-8 text ({exc.reason})") from None
    except RecursionError:
        raise ValueError(f"{path}: cannot read {what}: nested too deeply") from None
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = f" at line {where.line + 1}, column {where.column + 1}" if where else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise ValueError(f"{path}: cannot read {what}: not valid YAML{at}: {problem}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a {what} must be a mapping, got {type(data).__name__}")
    return data


def validate_mapping(cls: type[BaseModel], data: Any, source: str, prefix: tuple = ()):
    """``cls.model_validate(data)`` with errors as ``"<source>: key.path: message (got
    value)"``; a model validator's own ``ValueError`` keeps its message."""
    try:
        return cls.model_validate(data)
    except ValidationError as exc:
        raise ValueError(f"{source}: {format_validation_error(exc, prefix)}") from None
    except RecursionError:
        raise ValueError(f"{source}: nested too deeply") from None


def load_yaml(cls: type[BaseModel], path: str | os.PathLike, what: str | None = None):
    """Read and validate a YAML file as ``cls`` (see :func:`read_yaml`)."""
    what = what or _what(cls)
    return validate_mapping(cls, read_yaml(path, what), str(path))


def _what(cls: type) -> str:
    name = cls.__name__.removesuffix("Config")
    return f"{name.lower()} config" if name else "config"
