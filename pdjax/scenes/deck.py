"""TOML decks: one file per scene, read with the standard library's ``tomllib``.

The deck's tables are the fields of ``SceneSpec`` (``spec.py``): top-level ``name``,
``horizon``, ``m``, ``layout``, ``precision``; ``[body]``, ``[material]``, ``[run]``,
``[symmetry]``, ``[crack_line]``; ``[[loads]]`` and ``[[probes]]`` (arrays of tables).  SI
units throughout (m, s, kg, Pa, J/m^2).  The reader walks the spec's type hints, so every
key of the spec is a key of the deck and nothing else is: an unknown key (with the nearest
known name), a missing required key, a wrong type, a bad value, a region outside the body or
a broken mirror is one ``DeckError`` naming the key, raised before anything is compiled; a
file that is not UTF-8 text or not TOML is "not a TOML deck".  A scene past this machine's
memory is a ``ResourceError`` (``dynamics/resources.py``) raised before anything is
allocated, unless ``allow_large``.

Bundled decks live in ``pdjax/scenes/decks/``; ``bundled()`` lists them and a bare name
(``"sen"``) finds one.
"""

from __future__ import annotations

import dataclasses
import difflib
import os
import tomllib
import typing
from typing import Union

from .spec import SceneSpec

DECKS = os.path.join(os.path.dirname(__file__), "decks")


class DeckError(ValueError):
    """A deck that cannot be run: the message names the file, the key and what was expected."""


def bundled() -> dict:
    """Bundled deck names and paths."""
    return {f[:-5]: os.path.join(DECKS, f) for f in sorted(os.listdir(DECKS)) if f.endswith(".toml")}


def deck_path(deck: str) -> str:
    """A deck file, or the path of a bundled deck by name."""
    if os.path.isfile(deck):
        return deck
    decks = bundled()
    name = os.path.basename(deck)[:-5] if deck.endswith(".toml") else deck
    if name in decks and not os.path.dirname(deck):
        return decks[name]
    raise DeckError(f"{deck}: no such deck file, and no bundled deck of that name (bundled: {sorted(decks)})")


def _type_name(tp) -> str:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        return "a table"
    if origin is Union:
        return " or ".join(_type_name(a) for a in args if a is not type(None))
    if origin is tuple:
        return "a list"
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string",
            dict: "a table"}.get(tp, str(tp))


def _convert(tp, value, key: str):
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        return _dataclass(tp, value, key)
    if origin is Union:
        if value is None and type(None) in args:
            return None
        options = [a for a in args if a is not type(None)]
        if len(options) == 1:  # Optional[X]: X's own error (a list of the wrong length, ...)
            return _convert(options[0], value, key)
        for option in options:
            try:
                return _convert(option, value, key)
            except DeckError:
                continue
        raise DeckError(f"{key}: expected {_type_name(tp)}, got {value!r}")
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise DeckError(f"{key}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{key}.{i}") for i, v in enumerate(value))
        if len(value) != len(args):
            raise DeckError(f"{key}: expected a list of {len(args)}, got {value!r}")
        return tuple(_convert(a, v, f"{key}.{i}") for i, (a, v) in enumerate(zip(args, value)))
    if tp is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if tp is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if tp in (bool, str, dict) and isinstance(value, tp):
        return value
    raise DeckError(f"{key}: expected {_type_name(tp)}, got {value!r}")


def spec_from_tree(tree: dict, key: str = "") -> SceneSpec:
    """The ``SceneSpec`` of a parsed deck or of a results file's ``spec`` attribute (JSON)."""
    return _dataclass(SceneSpec, tree, key)


def _dataclass(cls, data, key: str):
    where = f"[{key}]" if key else "the deck's top level"
    if not isinstance(data, dict):
        raise DeckError(f"{key}: expected a table, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for name in data:
        if name not in fields:
            lower = {f.lower(): f for f in fields}
            near = [lower[m] for m in difflib.get_close_matches(name.lower(), list(lower), n=1)]
            hint = f"; did you mean {near[0]!r}?" if near else f"; known keys: {sorted(fields)}"
            raise DeckError(f"{_join(key, name)}: unknown key in {where}{hint}")
    kwargs = {}
    for name, f in fields.items():
        if name in data:
            kwargs[name] = _convert(hints[name], data[name], _join(key, name))
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise DeckError(f"{_join(key, name)}: missing required key in {where} ({_type_name(hints[name])})")
    try:
        return cls(**kwargs)
    except DeckError:
        raise
    except ValueError as err:
        raise DeckError(f"{_join(key, str(err))}") from None


def _join(key: str, name: str) -> str:
    return f"{key}.{name}" if key else name


def _set(tree: dict, dotted: str, text: str) -> None:
    """Apply one ``--set key=value`` (the value in TOML syntax; a bare word is a string)."""
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = text
    parts = dotted.split(".")
    node = tree
    for i, part in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        if isinstance(node, list):
            node = node[int(part)]
        else:
            node = node.setdefault(part, [] if nxt.isdigit() else {})
    last = parts[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


def parse_deck(text: str, source: str = "<deck>", overrides=()) -> SceneSpec:
    """A ``SceneSpec`` from deck text; ``overrides`` are ``"key=value"`` strings."""
    try:
        tree = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise DeckError(f"{source}: not a TOML deck: {err}") from None
    for item in overrides:
        if "=" not in item:
            raise DeckError(f"--set {item!r}: expected key=value")
        k, v = item.split("=", 1)
        try:
            _set(tree, k.strip(), v.strip())
        except (IndexError, ValueError, AttributeError, TypeError):
            raise DeckError(f"--set {item!r}: {k.strip()} is not a key of the deck") from None
    try:
        return _dataclass(SceneSpec, tree, "")
    except DeckError as err:
        raise DeckError(f"{source}: {err}") from None


def read_deck(deck: str, overrides=()) -> SceneSpec:
    """The ``SceneSpec`` of a deck file or bundled deck name."""
    path = deck_path(deck)
    name = os.path.basename(path)
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as err:
        raise DeckError(f"{name}: cannot read the deck: {err.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise DeckError(f"{name}: not a TOML deck: the file is not UTF-8 text (byte {err.start} is "
                        f"{raw[err.start:err.start + 1]!r}); a deck is a text file of key = value lines") from None
    return parse_deck(text, name, overrides)


def build_deck(spec: SceneSpec, source: str = "<deck>", allow_large: bool = False):
    """The ``Scene`` of a parsed deck; a build error becomes a ``DeckError`` naming ``source``
    (a scene too large for this machine stays a ``ResourceError``, refused unless
    ``allow_large``: ``dynamics/resources.py``)."""
    from ..dynamics.resources import ResourceError
    from .builder import build

    try:
        return build(spec, allow_large=allow_large)
    except DeckError:
        raise
    except ResourceError as err:
        raise ResourceError(f"{source}: {err}") from None
    except ValueError as err:
        raise DeckError(f"{source}: {err}") from None


def load_deck(deck: str, overrides=(), allow_large: bool = False):
    """The ``Scene`` of a deck (``DeckError`` before anything is compiled if it is wrong;
    ``ResourceError`` before anything is allocated if it cannot fit, unless ``allow_large``)."""
    return build_deck(read_deck(deck, overrides), os.path.basename(deck_path(deck)), allow_large)


def run_deck(deck: str, overrides=(), out=None, progress: bool = True, allow_large: bool = False, **kwargs):
    """Build and run a deck with its ``[run]`` settings; returns the ``Result``."""
    from ..driver import simulate

    spec = read_deck(deck, overrides)
    scene = build_deck(spec, os.path.basename(deck_path(deck)), allow_large)
    r = spec.run
    return simulate(scene, t_end=r.t_end, dt=r.dt, save_every=r.save_every, out=out,
                    snapshot_every=r.snapshot_every, progress=progress, fields=r.fields,
                    allow_large=allow_large, **kwargs)
