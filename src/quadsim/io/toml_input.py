"""Reading the TOML files a user names: one reader for scenario files and sweep specs.

:func:`read_toml` is the only place either loader opens a file. Whatever the
path names, it returns the parsed document or raises the caller's error with
one line of reason; it never blocks, never reads more than
:data:`MAX_FILE_BYTES` + 1 bytes, and never lets a ``RecursionError``,
``UnicodeDecodeError`` or ``OSError`` escape:

- only regular files are read: a directory, a FIFO, a device or a socket is
  refused from :func:`os.stat`, before it is opened (a FIFO would block, and
  ``/dev/zero`` never ends);
- a file larger than :data:`MAX_FILE_BYTES` is refused;
- the text must be UTF-8; a UTF-8 byte-order mark at the start is accepted and
  ignored (editors on Windows write one), a UTF-16 or UTF-32 one is refused by
  name;
- tables and arrays may nest at most :data:`MAX_NESTING` deep (the schemas
  need 5), so no later walk over the document can exhaust Python's stack.
"""

from __future__ import annotations

import codecs
import os
import stat
import tomllib
from collections.abc import Callable
from pathlib import Path

#: Largest file read (bytes): far above any scenario or sweep spec (the examples are < 4 KiB).
MAX_FILE_BYTES = 1 << 20
#: Deepest nesting of tables and arrays in a document (the root table is level 1).
MAX_NESTING = 32

_LIMIT = f"{MAX_FILE_BYTES} bytes (1 MiB)"
_UTF8_BOM = codecs.BOM_UTF8
#: Byte-order marks of encodings that are not UTF-8, longest first (UTF-32 LE starts as UTF-16 LE).
_OTHER_BOMS = (
    (codecs.BOM_UTF32_LE, "UTF-32"),
    (codecs.BOM_UTF32_BE, "UTF-32"),
    (codecs.BOM_UTF16_LE, "UTF-16"),
    (codecs.BOM_UTF16_BE, "UTF-16"),
)
_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def read_toml(path: str | os.PathLike, fail: Callable[[str], Exception], what: str) -> dict:
    """Parse the TOML file ``path``, or raise ``fail(reason)``.

    Parameters
    ----------
    path : path-like
        The file the user named.
    fail : callable
        Builds the exception to raise from a one-line reason (e.g. the
        ``ScenarioFileError`` of the file); the reason does not repeat the path.
    what : str
        What the file should be, for messages ("a scenario file").

    Returns
    -------
    dict
        The document as :func:`tomllib.loads` parses it.

    Raises
    ------
    Exception
        Whatever ``fail`` returns: for a missing or unreadable file, a file
        that is not a regular file, larger than :data:`MAX_FILE_BYTES`, not
        UTF-8, not TOML, or nested deeper than :data:`MAX_NESTING`.
    """
    data = _read_bytes(Path(path), fail, what)
    text = _decode(data, fail)
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise fail(f"invalid TOML: {error}") from None
    except RecursionError:
        # tomllib parses nested arrays and inline tables recursively.
        raise fail(f"invalid TOML: nested deeper than {MAX_NESTING} tables and arrays") from None
    depth = nesting_depth(document)
    if depth > MAX_NESTING:
        raise fail(f"tables and arrays nested {depth} deep; at most {MAX_NESTING} are read")
    return document


def nesting_depth(value: object) -> int:
    """Levels of tables and arrays in ``value`` (0 for a scalar, 1 for a flat table).

    Iterative, so that a deep document (table headers and dotted keys nest
    without recursing in the parser) cannot exhaust the stack here either.
    """
    deepest = 0
    stack = [(value, 1)]
    while stack:
        node, level = stack.pop()
        if isinstance(node, dict):
            children = node.values()
        elif isinstance(node, list):
            children = node
        else:
            continue
        deepest = max(deepest, level)
        if level > MAX_NESTING:
            return level  # deep enough to refuse: no need to walk the rest
        stack.extend((child, level + 1) for child in children)
    return deepest


def _read_bytes(path: Path, fail: Callable[[str], Exception], what: str) -> bytes:
    """At most ``MAX_FILE_BYTES`` bytes of the regular file ``path``."""
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise fail("no such file") from None
    except OSError as error:  # ENAMETOOLONG, EACCES on a folder, ENOTDIR, ELOOP...
        raise fail(f"cannot read: {error.strerror or error}") from None
    except ValueError as error:  # an embedded null byte
        raise fail(f"cannot read: {error}") from None
    if not stat.S_ISREG(info.st_mode):
        kind = next((name for test, name in _KINDS if test(info.st_mode)), "not a regular file")
        raise fail(f"is {kind}, not {what}")
    if info.st_size > MAX_FILE_BYTES:
        raise fail(f"{info.st_size} bytes, more than the {_LIMIT} a file may have")
    # O_NONBLOCK: if the path became a FIFO since the stat, opening it does not wait for a
    # writer; fstat then refuses it below.
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        descriptor = os.open(path, flags)
    except OSError as error:
        raise fail(f"cannot read: {error.strerror or error}") from None
    with os.fdopen(descriptor, "rb") as handle:
        try:
            if not stat.S_ISREG(os.fstat(handle.fileno()).st_mode):
                raise fail(f"is not a regular file, not {what}")
            # One byte more than the limit tells a file that grew since the stat.
            data = handle.read(MAX_FILE_BYTES + 1)
        except OSError as error:
            raise fail(f"cannot read: {error.strerror or error}") from None
    if len(data) > MAX_FILE_BYTES:
        raise fail(f"more than the {_LIMIT} a file may have")
    return data


def _decode(data: bytes, fail: Callable[[str], Exception]) -> str:
    """The UTF-8 text of ``data``, without a leading byte-order mark."""
    if data.startswith(_UTF8_BOM):
        return _utf8(data[len(_UTF8_BOM) :], fail)
    for mark, encoding in _OTHER_BOMS:
        if data.startswith(mark):
            raise fail(
                f"not UTF-8 text: starts with a {encoding} byte-order mark; save it as UTF-8"
            )
    return _utf8(data, fail)


def _utf8(data: bytes, fail: Callable[[str], Exception]) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        raise fail(
            f"not UTF-8 text: byte 0x{data[error.start]:02x} at offset {error.start} "
            f"(line {line}) is not valid UTF-8"
        ) from None
