"""Reading a description file's text and XML tree, with errors that name the file."""

from __future__ import annotations

import xml.etree.ElementTree as ET
import xml.parsers.expat
from pathlib import Path

from intermash_core.errors import HandAssetError

__all__ = ["read_description_text", "parse_xml", "element_lines", "source_line_map"]


def read_description_text(path: Path) -> str:
    """The text of a URDF/MJCF file; a missing or empty file is a :class:`HandAssetError`."""
    if not path.is_file():
        raise HandAssetError(f"hand description {str(path)!r} does not exist")
    text = path.read_text(encoding="utf-8", errors="replace")
    if not text.strip():
        raise HandAssetError(f"{path}: the file is empty; expected a URDF <robot> or MJCF <mujoco> document")
    return text


def parse_xml(text: str, path: Path) -> ET.Element:
    """The root element of ``text``; malformed XML is a :class:`HandAssetError` naming ``path``."""
    try:
        return ET.fromstring(text)
    except ET.ParseError as exc:
        raise HandAssetError(f"{path}: not well-formed XML ({exc})") from None


def element_lines(text: str) -> list[int]:
    """The line (1-based) on which each element of ``text`` starts, in document order.

    Document order is the order of ``ET.fromstring(text).iter()``, so the two zip element by element.
    """
    lines: list[int] = []
    p = xml.parsers.expat.ParserCreate()
    p.StartElementHandler = lambda name, attrs: lines.append(p.CurrentLineNumber)
    p.Parse(text, True)
    return lines


def source_line_map(root: ET.Element, source_lines: dict[int, int], written: str) -> dict[int, int]:
    """Map each line of ``written`` (``root`` serialised, possibly after elements were removed) to the line of
    the user's file its element came from; ``source_lines`` maps ``id(element)`` to that line, recorded from the
    original text with :func:`element_lines` before ``root`` was edited."""
    return {
        line: source_lines[id(el)]
        for el, line in zip(root.iter(), element_lines(written))
        if id(el) in source_lines
    }
