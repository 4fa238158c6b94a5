"""Reading a description file's text and XML tree, with errors that name the file."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from intermash_core.errors import HandAssetError

__all__ = ["read_description_text", "parse_xml"]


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
