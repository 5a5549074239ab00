"""Building altered SSP archives for the tests: the members of a packed archive, edited, and
written back as a new archive."""
from __future__ import annotations

import os
import zipfile
from pathlib import Path
from typing import Callable

from lxml import etree

from fmu_harness import ROOT
from hybridsim.ssp import NS

SSP_DIR = Path(os.environ.get("HYBRIDSIM_SSP_DIR", ROOT / "build" / "ssp"))
ANALOGUE = SSP_DIR / "two_dof_analogue.ssp"
SSD = "SystemStructure.ssd"


def archive(name: str) -> Path:
    """A packed archive of build/ssp (or $HYBRIDSIM_SSP_DIR), or a test failure that says how
    to build it."""
    return _built(SSP_DIR / f"{name}.ssp")


def _built(path: Path) -> Path:
    if not path.is_file():
        import pytest
        pytest.fail(f"{path} is not built: run 'make ssp'", pytrace=False)
    return path


def members(archive: Path = ANALOGUE) -> dict[str, bytes]:
    """Member name -> bytes, in archive order."""
    with zipfile.ZipFile(_built(archive)) as zf:
        return {name: zf.read(name) for name in zf.namelist()}


def write(path: Path, content: dict[str, bytes], declared: dict[str, int] | None = None) -> Path:
    """An archive of these members; `declared` overrides the uncompressed sizes recorded in the
    central directory (a ZIP bomb's claim, without writing the bytes)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in content.items():
            zf.writestr(name, data)
        for info in zf.filelist:
            if declared and info.filename in declared:
                info.file_size = declared[info.filename]
    return path


def edited_xml(data: bytes, edit: Callable[[etree._Element], None]) -> bytes:
    """An SSD or SSV changed by edit(root) (lines kept: attribute edits stay on their line)."""
    root = etree.fromstring(data)
    edit(root)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


def xpath(root: etree._Element, path: str) -> list[etree._Element]:
    return root.xpath(path, namespaces=dict(NS))
