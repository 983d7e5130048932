"""Safe streaming XML reading: every problem becomes one ``UserInputError`` line ``FILE: line N: reason``.

XML is read with expat in a streaming way and never processes DTDs: a DOCTYPE or ENTITY
declaration is rejected outright, so neither internal entity expansion ("billion laughs") nor
external entities can happen.
"""
from __future__ import annotations

import codecs
import os
import re
from pathlib import Path
from typing import BinaryIO
from xml.parsers import expat

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import display

MAX_FILE_BYTES = 200 * 1024 * 1024
SNIFF_BYTES = 64 * 1024
CHUNK_BYTES = 1024 * 1024
MAX_DEPTH = 64

# expat errors that mean the input stopped before the document was complete
_TRUNCATED = {expat.errors.codes[e] for e in (
    expat.errors.XML_ERROR_NO_ELEMENTS, expat.errors.XML_ERROR_UNCLOSED_TOKEN,
    expat.errors.XML_ERROR_PARTIAL_CHAR, expat.errors.XML_ERROR_UNCLOSED_CDATA_SECTION)}


class Bad(Exception):
    """A reason without the file/line prefix (added by `parse_xml`)."""


def show_path(path: str | os.PathLike) -> str:
    """A path as users should read it (relative to the current folder when inside it); never raises."""
    if not str(path):
        return "''"
    try:
        return display(path)
    except Exception:  # noqa: BLE001 - odd paths (NUL bytes, loops) are shown as given
        return str(path)


def open_checked(path: str | os.PathLike, shown: str) -> tuple[BinaryIO, bytes]:
    """Cheap pre-checks; returns (open binary file, first chunk) positioned after that chunk."""
    p = Path(path)
    if not p.exists():
        raise UserInputError(f"{shown}: no such file")
    if p.is_dir():
        raise UserInputError(f"{shown}: is a directory, not a file")
    if not p.is_file():
        raise UserInputError(f"{shown}: not a regular file")
    size = p.stat().st_size
    if size == 0:
        raise UserInputError(f"{shown}: empty file")
    if size > MAX_FILE_BYTES:
        raise UserInputError(f"{shown}: file too large ({size / 2**20:.0f} MB > {MAX_FILE_BYTES / 2**20:.0f} MB)")
    try:
        f = open(p, "rb")
    except OSError as exc:
        raise UserInputError(f"{shown}: cannot read: {exc.strerror or exc}") from None
    try:
        head = f.read(SNIFF_BYTES)
        _sniff_text(head, shown, more=len(head) < size)
    except BaseException:
        f.close()
        raise
    return f, head


def _sniff_text(head: bytes, shown: str, more: bool) -> None:
    """Reject binary or non-text data from the first bytes."""
    if head.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        return  # expat decodes UTF-16 itself (NUL bytes are legitimate there)
    nul = head.find(b"\x00")
    if nul >= 0:
        raise UserInputError(f"{shown}: binary file (NUL byte at offset {nul}), not a text file")
    body = head[3:] if head.startswith(codecs.BOM_UTF8) else head
    if not body.strip():
        if not more:
            raise UserInputError(f"{shown}: empty file (only white space)")
        return
    declared = re.match(rb"\s*<\?xml[^>]*encoding\s*=\s*[\"']([A-Za-z0-9._-]+)", body)
    if declared is None or declared.group(1).lower().replace(b"-", b"") in (b"utf8", b"usascii", b"ascii"):
        try:
            codecs.getincrementaldecoder("utf-8")().decode(body, final=not more)
        except UnicodeDecodeError as exc:
            line = body[: exc.start].count(b"\n") + 1
            raise UserInputError(f"{shown}: line {line}: not UTF-8 text (undecodable byte {body[exc.start]:#04x});"
                                 " binary file or wrong encoding?") from None


def _check_xml_start(head: bytes, shown: str) -> None:
    if head.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        return
    body = head[3:] if head.startswith(codecs.BOM_UTF8) else head
    stripped = body.lstrip()
    if stripped and not stripped.startswith(b"<"):
        preview = stripped[:20].decode("utf-8", "replace").splitlines()[0]
        raise UserInputError(f"{shown}: not an XML file (starts with {preview!r})")


class XmlHandler:
    """Base for streamed XML checks: `root`, `start` and `end` per element, `finish` at the end.

    Each may raise `Bad`; `line` is the line of the element being handled and `stack` the names
    of the open elements (the current one last).
    """

    root_names: tuple[str, ...] = ()
    kind = "XML"

    def __init__(self, shown: str):
        self.shown = shown
        self.line = 0
        self.stack: list[str] = []

    def root(self, name: str, attrs: dict) -> None:
        pass

    def start(self, name: str, attrs: dict) -> None:
        pass

    def end(self, name: str) -> None:
        pass

    def finish(self) -> None:
        pass


def parse_xml(path: str | os.PathLike, handler: XmlHandler) -> None:
    """Stream `path` through expat into `handler`; every problem becomes UserInputError."""
    shown = handler.shown
    f, head = open_checked(path, shown)
    with f:
        _check_xml_start(head, shown)
        parser = expat.ParserCreate()
        parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)

        def refuse(reason):
            def handle(*args):
                handler.line = parser.CurrentLineNumber
                raise Bad(reason.format(*args))
            return handle

        def start(name, attrs):
            handler.line = parser.CurrentLineNumber
            stack = handler.stack
            if not stack:
                if handler.root_names and name not in handler.root_names:
                    raise Bad(f"root element is <{name}>, expected <{handler.root_names[0]}>"
                              f" (not a {handler.kind} file?)")
                stack.append(name)
                handler.root(name, attrs)
                return
            if len(stack) >= MAX_DEPTH:
                raise Bad(f"elements nested deeper than {MAX_DEPTH} levels")
            stack.append(name)
            handler.start(name, attrs)

        def end(name):
            handler.line = parser.CurrentLineNumber
            handler.end(name)
            handler.stack.pop()

        def xml_decl(version, encoding, standalone):
            handler.line = parser.CurrentLineNumber
            if version not in ("1.0", "1.1"):
                raise Bad(f"unsupported XML version {version!r} in the XML declaration (use 1.0)")

        parser.XmlDeclHandler = xml_decl
        parser.StartDoctypeDeclHandler = refuse(
            "DOCTYPE declaration ({0!r}) not allowed: DTDs and entities are never processed")
        parser.EntityDeclHandler = parser.UnparsedEntityDeclHandler = refuse(
            "ENTITY declaration ({0!r}) not allowed: entities are never expanded")
        parser.ExternalEntityRefHandler = refuse("external entity reference not allowed")
        parser.StartElementHandler = start
        parser.EndElementHandler = end

        at_end = False
        try:
            chunk = head
            while chunk:
                parser.Parse(chunk, False)
                chunk = f.read(CHUNK_BYTES)
            at_end = True
            parser.Parse(b"", True)
        except expat.ExpatError as exc:
            reason = expat.ErrorString(exc.code)
            if at_end and exc.code in _TRUNCATED:
                reason += " (the file ends before the XML is complete: truncated?)"
            raise UserInputError(f"{shown}: line {exc.lineno}: {reason}") from None
        except Bad as exc:
            raise UserInputError(f"{shown}: line {handler.line}: {exc}") from None
        except OSError as exc:
            raise UserInputError(f"{shown}: cannot read: {exc.strerror or exc}") from None
        except (LookupError, ValueError) as exc:
            # expat's handling of the declared encoding: unknown or multi-byte codecs
            if "encoding" not in str(exc):
                raise
            raise UserInputError(f"{shown}: line {parser.CurrentLineNumber}: unsupported encoding in the XML"
                                 f" declaration ({exc}); save the file as UTF-8") from None
    try:
        handler.finish()
    except Bad as exc:
        raise UserInputError(f"{shown}: {exc}") from None
