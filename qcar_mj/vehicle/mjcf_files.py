"""Every file an MJCF model pulls in, checked before MuJoCo reads any of it.

MuJoCo opens what a model names (``<include file>``, the ``file`` of a mesh, height field,
skin or texture, a cube texture's six faces) itself, and blocks for ever on a FIFO or
reads a device without end. `check_mjcf_files` reads the main file and each include with
`qcar_mj.inputs.files.read_text` (a regular file of bounded size, UTF-8), parses them
with the standard library's XML parser, and checks every asset file with
`qcar_mj.inputs.files.check_readable` where MuJoCo will look for it: includes relative
to the main file's folder, assets relative to it and to the ``<compiler>``'s
``meshdir`` (meshes, height fields, skins), ``texturedir`` (textures) or ``assetdir``
(both), absolute paths as they are (MuJoCo's rules, MJCF reference "compiler" and
"include").
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

from qcar_mj.errors import InputError
from qcar_mj.inputs.files import MAX_TEXT_BYTES, check_readable, read_text, shown

__all__ = ["MAX_ASSET_BYTES", "MAX_INCLUDES", "check_mjcf_files"]

#: Largest asset file (mesh, texture, height field) a model may name (bytes, our choice):
#: a vehicle's drawing needs far less.
MAX_ASSET_BYTES = 100 * 2**20
#: Most ``<include>`` elements followed in one model (our choice; MuJoCo itself refuses
#: an include that repeats, so a real model has a handful).
MAX_INCLUDES = 100
#: Attributes naming a file, by element: a cube or skybox texture has six faces.
_FILE_ATTRIBUTES = {
    "mesh": ("file",),
    "hfield": ("file",),
    "skin": ("file",),
    "texture": ("file", "fileright", "fileleft", "fileup", "filedown", "filefront", "fileback"),
}
#: The ``<compiler>`` folder of each asset element (``assetdir`` is the fallback).
_ASSET_DIR = {"mesh": "meshdir", "hfield": "meshdir", "skin": "meshdir", "texture": "texturedir"}


def check_mjcf_files(path: str | os.PathLike[str]) -> None:
    """Check the MJCF file ``path``, its includes and its asset files (module docstring).

    Raises
    ------
    InputError
        naming the file at fault (the main file, an include or an asset) and what is
        wrong with it: missing, a folder, a FIFO or device, too large, not UTF-8, not
        XML, or more than `MAX_INCLUDES` includes.
    """
    main = Path(path)
    folder = main.parent
    trees = [_parse(main, "model file")]
    pending = list(trees)
    includes = 0
    while pending:
        root = pending.pop()
        for element in root.iter("include"):
            name = element.get("file")
            if name is None:
                continue  # MuJoCo reports it
            includes += 1
            if includes > MAX_INCLUDES:
                raise InputError(
                    f"model file {shown(main)}: more than {MAX_INCLUDES} <include> elements"
                )
            tree = _parse(_resolve(folder, name), f"model file {shown(main)}: <include>")
            trees.append(tree)
            pending.append(tree)
    dirs: dict[str, str] = {}
    for root in trees:
        for compiler in root.iter("compiler"):
            dirs.update({k: v for k, v in compiler.attrib.items() if k.endswith("dir")})
    for root in trees:
        for tag, attributes in _FILE_ATTRIBUTES.items():
            sub = dirs.get(_ASSET_DIR[tag], dirs.get("assetdir", ""))
            for element in root.iter(tag):
                for attribute in attributes:
                    name = element.get(attribute)
                    if name:
                        check_readable(
                            _resolve(folder / sub, name),
                            f"model file {shown(main)}: <{tag}> {attribute}",
                            MAX_ASSET_BYTES,
                        )


def _resolve(folder: Path, name: str) -> Path:
    path = Path(name)
    return path if path.is_absolute() else folder / path


def _parse(path: Path, what: str) -> ET.Element:
    text = read_text(path, what, MAX_TEXT_BYTES)
    try:
        return ET.fromstring(text)
    except ET.ParseError as exc:
        raise InputError(f"{what} {shown(path)}: not valid XML: {exc}") from None
