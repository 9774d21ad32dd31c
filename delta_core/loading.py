"""Bounded, strict reading of the suite's small text files (robot and gain descriptions, CSV).

Why a module of its own: a path given on a command line or in a ROS
parameter may name anything -- a FIFO (reading blocks forever), ``/dev/zero``
(never ends), a directory, a binary file, a secret.  Every reader here

* accepts regular files only, refused before they are opened for reading;
* reads at most ``max_bytes`` (refused with the limit named, not truncated);
* decodes UTF-8 strictly and names the byte offset of a bad byte;
* never echoes the file's content in an error (a file that is not what it
  should be may be a secret: ``--robot /etc/shadow``).

``parse_description`` parses YAML or TOML strictly: no anchors, aliases or
merge keys (an alias bomb expands a 1 kB file into gigabytes), one value per
key, a bounded number of values and nesting depth.
"""
from __future__ import annotations

import math
import numbers
import os
import re
import stat
from dataclasses import fields
from pathlib import Path

from .errors import DescriptionError, InputError

DESCRIPTION_MAX_BYTES = 1 << 20      # a robot or gains file is ~1 kB: 1 MiB is generous
DESCRIPTION_MAX_VALUES = 2_000       # scalars + lists + mappings: a robot file has ~40
DESCRIPTION_MAX_DEPTH = 32           # nesting of lists/mappings


def _kind_of(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def read_bytes(path, max_bytes: int) -> bytes:
    """The bytes of a regular file of at most ``max_bytes``; InputError naming the path otherwise."""
    where = str(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise InputError(where, "does not exist") from None
    except (OSError, ValueError) as exc:      # ValueError: an embedded NUL in the name
        raise InputError(where, f"cannot be accessed: {_os_reason(exc)}") from None
    _check_regular(where, st, max_bytes)
    try:
        # O_NONBLOCK: a FIFO swapped in after the stat must not block the open
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except OSError as exc:
        raise InputError(where, f"cannot be read: {_os_reason(exc)}") from None
    try:
        _check_regular(where, os.fstat(fd), max_bytes)
        chunks, total = [], 0
        while total <= max_bytes:
            chunk = os.read(fd, min(1 << 16, max_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
    except OSError as exc:
        raise InputError(where, f"cannot be read: {_os_reason(exc)}") from None
    finally:
        os.close(fd)
    if total > max_bytes:
        raise InputError(where, f"is larger than the limit of {max_bytes} bytes")
    return b"".join(chunks)


def _check_regular(where: str, st, max_bytes: int) -> None:
    if not stat.S_ISREG(st.st_mode):
        raise InputError(where, f"is {_kind_of(st.st_mode)}; a regular file is needed")
    if st.st_size > max_bytes:
        raise InputError(where, f"is {st.st_size} bytes, larger than the limit of {max_bytes} bytes")


def _os_reason(exc: Exception) -> str:
    return getattr(exc, "strerror", None) or type(exc).__name__


def read_text(path, max_bytes: int) -> str:
    """A regular UTF-8 text file of at most ``max_bytes`` (a leading BOM is dropped)."""
    data = read_bytes(path, max_bytes)
    nul = data.find(b"\0")
    if nul >= 0:
        raise InputError(str(path), f"is binary, not text (NUL byte at offset {nul})")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(str(path), f"is not UTF-8 text (bad byte at offset {exc.start})") from None
    return text[1:] if text.startswith("\ufeff") else text


# ----------------------------------------------------------------------------- YAML / TOML


def _quiet(text: str) -> str:
    """A parser's message with anything quoted from the file removed, on one line."""
    return " ".join(re.sub(r"('[^']*'|\"[^\"]*\")", "'…'", str(text)).split())


def _yaml_loader():
    import yaml

    class StrictLoader(yaml.SafeLoader):
        """SafeLoader without anchors/aliases/merge keys, duplicate keys or unbounded size."""

        def __init__(self, stream):
            super().__init__(stream)
            self._values = 0
            self._depth = 0

        def compose_node(self, parent, index):
            event = self.peek_event()
            if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None) is not None:
                raise _YamlRefusal("anchors and aliases (& and *) are not allowed", event.start_mark)
            self._values += 1
            if self._values > DESCRIPTION_MAX_VALUES:
                raise _YamlRefusal(f"holds more than {DESCRIPTION_MAX_VALUES} values (the limit)",
                                   event.start_mark)
            self._depth += 1
            try:
                if self._depth > DESCRIPTION_MAX_DEPTH:
                    raise _YamlRefusal(f"nests deeper than {DESCRIPTION_MAX_DEPTH} levels (the limit)",
                                       event.start_mark)
                return super().compose_node(parent, index)
            finally:
                self._depth -= 1

        def construct_mapping(self, node, deep=False):
            if not isinstance(node, yaml.MappingNode):
                return super().construct_mapping(node, deep)
            seen = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    raise _YamlRefusal("merge keys (<<) are not allowed", key_node.start_mark)
                key = self.construct_object(key_node, deep=True)
                try:
                    dup = key in seen
                except TypeError:
                    raise _YamlRefusal("a mapping key must be a plain value", key_node.start_mark) from None
                if dup:
                    shown = f"'{key}'" if _plain_name(key) else "a key"
                    raise _YamlRefusal(f"{shown} appears twice in one mapping (one value per key)",
                                       key_node.start_mark)
                seen.add(key)
            return super().construct_mapping(node, deep)

    # YAML 1.2 (and TOML) read 1e3 and 2E-5 as floats; PyYAML's 1.1 rules read them as text.
    # Users write them unquoted and mean numbers; a quoted "1e3" stays text and is refused.
    StrictLoader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
        list("-+0123456789."))
    return StrictLoader


class _YamlRefusal(Exception):
    def __init__(self, reason, mark):
        super().__init__(reason)
        self.reason = reason
        self.mark = mark


def _at(mark) -> str:
    return f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""


def _parse_yaml(text: str, where: str):
    import yaml

    loader = _yaml_loader()(text)
    try:
        return loader.get_single_data()
    except _YamlRefusal as exc:
        raise InputError(where, f"{exc.reason}{_at(exc.mark)}") from None
    except yaml.MarkedYAMLError as exc:
        raise InputError(where, f"cannot be parsed as YAML: {_quiet(exc.problem or exc.context)}"
                         f"{_at(exc.problem_mark)}") from None
    except yaml.YAMLError as exc:
        raise InputError(where, f"cannot be parsed as YAML: {_quiet(exc)}") from None
    except RecursionError:
        raise InputError(where, "nests too deeply") from None
    finally:
        loader.dispose()


def _parse_toml(text: str, where: str):
    import tomllib

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(where, f"cannot be parsed as TOML: {_quiet(exc)}") from None
    except RecursionError:
        raise InputError(where, "nests too deeply") from None
    count = _count_values(data, 0)
    if count > DESCRIPTION_MAX_VALUES:
        raise InputError(where, f"holds more than {DESCRIPTION_MAX_VALUES} values (the limit)")
    return data


def _count_values(v, depth: int) -> int:
    if depth > DESCRIPTION_MAX_DEPTH:
        return DESCRIPTION_MAX_VALUES + 1
    if isinstance(v, dict):
        items = list(v.values())
    elif isinstance(v, list):
        items = v
    else:
        return 1
    n = 1
    for x in items:
        n += _count_values(x, depth + 1)
        if n > DESCRIPTION_MAX_VALUES:
            break
    return n


def parse_description(path) -> object:
    """A YAML (or, by its ``.toml`` suffix, TOML) description file, read with every bound above."""
    where = str(path)
    text = read_text(path, DESCRIPTION_MAX_BYTES)
    if Path(where).suffix.lower() == ".toml":
        return _parse_toml(text, where)
    return _parse_yaml(text, where)


# ----------------------------------------------------------------------------- values in messages


def _plain_name(key) -> bool:
    return isinstance(key, str) and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.\-]{0,47}", key) is not None


def refuse_unknown_fields(cls, data, prefix: str, source) -> None:
    """DescriptionError naming the first key of ``data`` that is not a field of the dataclass ``cls``.

    ``prefix``: where the mapping sits in the file ("drive.", "scenario.", "" at the root).
    """
    known = {f.name for f in fields(cls)}
    for k in data:
        if k not in known:
            raise DescriptionError(f"{prefix}{shown_key(k)}", f"unknown field (known: {sorted(known)})", source)


def shown_key(key) -> str:
    """A key for an error message: itself when it looks like a field name, else a neutral word."""
    return key if _plain_name(key) else "<an invalid key>"


def shown(value) -> str:
    """A value for an error message, short and never a dump of a file's content."""
    if isinstance(value, bool) or value is None:
        return repr(value)
    if isinstance(value, numbers.Real):
        try:
            return f"{float(value)!r}"
        except OverflowError:
            return "an integer too large for a float"
    if isinstance(value, str):
        if len(value) > 24 or not value.isprintable():
            return f"a string of {len(value)} characters"
        try:
            float(value)
        except ValueError:
            return repr(value)
        # a number in quotes is text
        return f"the text {value!r}, not a number (write it without quotes)"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)} items"
    if isinstance(value, dict):
        return f"a mapping of {len(value)} keys"
    return f"a value of type {type(value).__name__}"


def real_number(value) -> bool:
    """A finite real number, and not a boolean (YAML's ``yes`` is not 1)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or type(value).__name__ == "bool_":
        return False
    try:
        return math.isfinite(float(value))
    except (OverflowError, ValueError, TypeError):
        return False
