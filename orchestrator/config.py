"""Load TOML documents (system and study configs) with command-line overrides.

Every user-facing error is a :class:`ConfigError` that names the file, the dotted key, the
line (where it can be found in the text) and what would fix it. The CLI prints it without a
traceback.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from .paths import resolve_config


class ConfigError(Exception):
    """A user's mistake in a config file or an override.

    Parameters
    ----------
    message : str
        What is wrong.
    path : str or Path, optional
        The file the error is in.
    key : str, optional
        The dotted key, e.g. ``components.channel.T1``.
    line : int, optional
        1-based line number in ``path``.
    fix : str, optional
        What would fix it.
    """

    def __init__(self, message, path=None, key=None, line=None, fix=None):
        self.message, self.path, self.key, self.line, self.fix = message, path, key, line, fix
        super().__init__(str(self))

    def __str__(self) -> str:
        return located(self.message, self.path, self.key, self.line, self.fix)


def located(message: str, path=None, key: str | None = None, line: int | None = None,
            fix: str | None = None) -> str:
    """``FILE:LINE: [KEY] MESSAGE Fix: FIX``: how every user-facing error reads (config errors
    and run-time failures alike)."""
    where = str(path) if path else "<config>"
    if line:
        where += f":{line}"
    text = f"{where}: "
    if key:
        text += f"[{key}] "
    text += message
    if fix:
        text += f" Fix: {fix}"
    return text


@dataclass
class Document:
    """A parsed TOML document with its source text, for error locations."""

    data: dict
    path: Path | None = None
    text: str = ""
    overridden: set = field(default_factory=set)

    def line_of(self, key: str) -> int | None:
        """Best-effort line of a dotted key in the source text (None if not found).

        An element of an array of tables is written ``name[i]`` (``parameter[1].path``)."""
        if not self.text or key in self.overridden:
            return None
        parts = key.split(".")
        lines = self.text.splitlines()
        table_re = re.compile(r"^\s*(\[+)\s*([^\]]+?)\s*\]+\s*(#.*)?$")  # a comment may follow
        current: list[str] = []
        seen: dict = {}  # array-of-tables name -> index of its latest element
        for number, line in enumerate(lines, start=1):
            match = table_re.match(line)
            if match:
                current = [p.strip().strip('"') for p in match.group(2).split(".")]
                if len(match.group(1)) == 2:  # [[name]]: the next element of an array
                    name = ".".join(current)
                    seen[name] = seen.get(name, -1) + 1
                    current = current[:-1] + [f"{current[-1]}[{seen[name]}]"]
                if current == parts:
                    return number
                continue
            assign = re.match(r"^\s*([A-Za-z0-9_\-\"\.]+)\s*=", line)
            if assign:
                name = [p.strip().strip('"') for p in assign.group(1).split(".")]
                if current + name == parts:
                    return number
        # fall back to the table that holds the key
        if len(parts) > 1:
            return self.line_of(".".join(parts[:-1]))
        return None

    def with_overrides(self, overrides: Iterable[str] = ()) -> "Document":
        """A deep copy with ``DOTTED.PATH=VALUE`` overrides applied (this one is unchanged)."""
        data = copy.deepcopy(self.data)
        return Document(data, self.path, self.text, set(self.overridden) | apply_overrides(data, overrides))

    def output_dir(self, out=None) -> Path:
        """The output directory, created: ``out``, else ``[output] dir``, else
        ``out/<config name>``. A directory that cannot be created is a :class:`ConfigError`,
        raised before anything runs."""
        path = Path(out or self.get("output.dir") or Path("out") / (self.path.stem if self.path else "config"))
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"cannot create the output directory {str(path)!r}: {exc.strerror}.",
                              self.path, None, None, "give a writable --out directory.") from None
        return path

    def error(self, message: str, key: str | None = None, fix: str | None = None) -> ConfigError:
        """Build a :class:`ConfigError` located at ``key`` in this document."""
        return ConfigError(message, self.path, key, self.line_of(key) if key else None, fix)

    def get(self, key: str, default: Any = None) -> Any:
        """Value at a dotted key, or ``default``; ``name[i]`` is element ``i`` of an array (as
        in :meth:`line_of`, e.g. ``experiment.design[0].recipe``)."""
        node: Any = self.data
        for part in key.split("."):
            match = re.fullmatch(r"(.+)\[(\d+)\]", part)
            name, index = (match.group(1), int(match.group(2))) if match else (part, None)
            if not isinstance(node, dict) or name not in node:
                return default
            node = node[name]
            if index is not None:
                if not isinstance(node, list) or index >= len(node):
                    return default
                node = node[index]
        return node

    def table(self, key: str, allowed=None) -> dict:
        """The table at ``key`` (``{}`` when absent); with ``allowed``, its keys are checked."""
        value = self.get(key, {})
        if not isinstance(value, dict):
            raise self.error("must be a table.", key, f"write it as [{key}]"
                             + (f" with {', '.join(allowed)}." if allowed else "."))
        if allowed is not None:
            self.check_keys(key, value, allowed)
        return value

    def check_keys(self, key: str, table: dict, allowed) -> None:
        """A :class:`ConfigError` for the first key of ``table`` (found at ``key``, "" for the
        top level) that is not in ``allowed``: a misspelt key is an error, never ignored."""
        for name in table:
            if name not in allowed:
                raise self.error(f"unknown key {name!r}.", f"{key}.{name}" if key else name,
                                 f"use one of {', '.join(allowed)}.")

    def choice(self, key: str, choices, default):
        """The value at ``key`` (``default`` when absent), one of ``choices``."""
        value = self.get(key, default)
        if value not in choices:
            raise self.error(f"must be one of {', '.join(map(str, choices))}, got {value!r}.", key,
                             f"write {key.split('.')[-1]} = \"{choices[0]}\".")
        return value

    def number(self, key: str, default: float | None = None, *, minimum: float | None = None,
               positive: bool = False, integer: bool = False, maximum: float | None = None,
               why: str = "") -> float:
        """A finite number at ``key`` (checked), or ``default`` when the key is absent.

        ``why`` explains a ``maximum`` in its error message."""
        value = self.get(key, None)
        if value is None:
            if default is None:
                raise self.error("is required.", key, f"add `{key.split('.')[-1]} = <number>`.")
            return default
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(f"must be a number, got {value!r}.", key, "write a plain number.")
        if not math.isfinite(value):
            raise self.error(f"must be finite, got {value!r}.", key, "write a finite number.")
        if integer and value != int(value):
            raise self.error(f"must be an integer, got {value!r}.", key, "write a whole number.")
        if positive and value <= 0:
            raise self.error(f"must be > 0, got {value!r}.", key, "use a positive value.")
        if minimum is not None and value < minimum:
            raise self.error(f"must be >= {minimum}, got {value!r}.", key,
                             f"use a value of at least {minimum}.")
        if maximum is not None and value > maximum:
            raise self.error(f"must be <= {maximum:g}, got {value!r}{why}.", key,
                             f"use a value of at most {maximum:g}.")
        return int(value) if integer else value

    def within_limit(self, name: str, default: int, amount: float, key: str, what: str,
                     fix: str) -> None:
        """Refuse work beyond the limit ``limits.<name>`` (``default`` unless the document's
        ``[limits]`` table sets it) before any of it is done.

        Parameters
        ----------
        name : str
            The key in ``[limits]``.
        default : int
            The limit when ``[limits]`` does not set it.
        amount : float
            How much work the document asks for (may be inf).
        key : str
            The key that asks for it (where the error points).
        what : str
            What ``amount`` counts, e.g. ``"(stop - start) / step"``.
        fix : str
            How to ask for less.

        Raises
        ------
        ConfigError
            Naming the key, the amount, the limit and how to lift it.
        """
        limit = self.number(f"limits.{name}", default, integer=True, minimum=1)
        if not amount <= limit:
            lift = (f"; or lift the limit: [limits] {name} = {math.ceil(amount)} (or --set "
                    f"limits.{name}={math.ceil(amount)})" if amount < 1e15 else "")
            raise self.error(f"{what} = {amount:.4g} is more than the limit limits.{name} = {limit}.",
                             key, f"{fix}{lift}.")


#: The deepest nesting of tables and arrays a config may have (the shipped ones: 4); deeper is
#: refused, not left to a RecursionError of the parser or of a later copy.
MAX_DEPTH = 100


def depth(value) -> int:
    """How deeply tables and arrays nest in ``value`` (0 for a number or string); counted
    without recursion, so any depth can be measured."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        node, level = stack.pop()
        children = node.values() if isinstance(node, dict) else node if isinstance(node, list) else ()
        for child in children:
            stack.append((child, level + 1))
        deepest = max(deepest, level)
    return deepest


class TooDeep(tomllib.TOMLDecodeError):
    """A TOML text nested beyond :data:`MAX_DEPTH`."""


def load_toml(text: str) -> dict:
    """``tomllib.loads``; a text nested beyond :data:`MAX_DEPTH` is a :class:`TooDeep` (the
    parser recurses: 100,000 ``[`` were a RecursionError)."""
    try:
        data = tomllib.loads(text)
    except RecursionError:
        data = None
    if data is None or depth(data) > MAX_DEPTH:
        raise TooDeep(f"tables or arrays nested more than {MAX_DEPTH} deep")
    return data


def parse_value(text: str, source="--set") -> Any:
    """Parse an override's value as a TOML value; a bare word is a string.

    Raises
    ------
    ConfigError
        When the value is nested beyond :data:`MAX_DEPTH`.
    """
    try:
        return load_toml(f"v = {text}")["v"]
    except TooDeep as exc:
        raise ConfigError(f"the value {text[:20]!r}... is not TOML: {exc}.", source, None, None,
                          "give a number, a string or a short list.") from None
    except tomllib.TOMLDecodeError:
        return text


def set_path(data: dict, key: str, value, source=None) -> None:
    """Set the dotted ``key`` of ``data`` to ``value`` in place, creating tables on the way;
    ``name[i]`` is element ``i`` of an existing array of tables (``experiment.design[0].b``).

    Raises
    ------
    ConfigError
        When a part of the key is empty, or names a value instead of a table.
    """
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ConfigError(f"{key!r} has an empty key part.", source, key or None, None,
                          "write DOTTED.PATH, e.g. components.channel.T1.")
    node = data
    for part in parts[:-1]:
        match = re.fullmatch(r"(.+)\[(\d+)\]", part)
        if match:  # name[i]: element i of an existing array of tables
            items = node.get(match.group(1))
            index = int(match.group(2))
            if not isinstance(items, list) or index >= len(items) or not isinstance(items[index], dict):
                raise ConfigError(f"cannot set {key}: {part!r} is not an element of an array of "
                                  "tables.", source, key, None,
                                  f"index an existing [[{match.group(1)}]] entry (from 0).")
            node = items[index]
            continue
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(f"cannot set {key}: {part!r} is a value, not a table.",
                              source, key, None, "set the value itself or a sibling key.")
        node = child
    node[parts[-1]] = value


def apply_overrides(data: dict, overrides: Iterable[str], source: str = "--set") -> set:
    """Apply ``DOTTED.PATH=VALUE`` overrides (values parsed as TOML) to ``data`` in place;
    return the keys set."""
    keys = set()
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r} has no '='.", source, None, None,
                              "write --set DOTTED.PATH=VALUE, e.g. --set components.channel.T1=0.02.")
        key, text = item.split("=", 1)
        set_path(data, key.strip(), parse_value(text.strip(), source), source)
        keys.add(key.strip())
    return keys


def load_document(path: str | Path, overrides: Iterable[str] = ()) -> Document:
    """Read a TOML file and apply overrides.

    Raises
    ------
    ConfigError
        When the file is missing or not valid TOML (with the line), or an override is malformed.
    """
    path = resolve_config(path)
    if not path.is_file():
        raise ConfigError("file not found.", path, fix="check the path (`telecosim configs` lists "
                          "the shipped configs, which can be named as configs/NAME.toml from anywhere).")
    raw = path.read_bytes()
    if raw.startswith(b"PK\x03\x04"):  # a zip archive: an FMU, an SSP package
        raise ConfigError("is a zip archive (an FMU?), not a TOML config.", path, None, None,
                          f'name an FMU in a config: [components.NAME] fmu = "{path.name}".')
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"is not UTF-8 text: byte {raw[exc.start]:#04x} at position {exc.start} "
                          "is not UTF-8.", path, None, raw[:exc.start].count(b"\n") + 1,
                          "save the config as UTF-8 (TOML files are UTF-8).") from None
    try:
        data = load_toml(text)
    except tomllib.TOMLDecodeError as exc:
        match = re.search(r"line (\d+)", str(exc))
        raise ConfigError(f"not valid TOML: {exc}.", path, None,
                          int(match.group(1)) if match else None,
                          "correct the TOML syntax at that line.") from None
    data = copy.deepcopy(data)
    overridden = apply_overrides(data, overrides)
    return Document(data=data, path=path, text=text, overridden=overridden)
