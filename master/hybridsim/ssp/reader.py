"""Reading SSP 1.0 system structure descriptions (.ssd), parameter sets (.ssv) and archives
(.ssp), validated against the schemas that ship with fmpy, with errors located by file and line.

An `.ssp` is self-contained: it is unpacked into a temporary folder that lives as long as the
returned `SystemDescription` is in use (`open_system` is a context manager), within limits on
its size and number of members, and its references (`resources/airframe_bo105.fmu`) are
resolved inside it only. A loose `.ssd` resolves them against its own folder, then against the
folder `parameters/` beside it (where the source tree keeps its .ssv files). References are
relative paths below the SSD: absolute ones, URIs with a scheme and `..` are refused. Only
when the caller passes search folders (the CLI's --search) is a reference that is not found
looked up there by its file name. Messages cite an archive's members as
`archive.ssp!/SystemStructure.ssd:17`, never the temporary folder.
"""
from __future__ import annotations

import contextlib
import math
import zipfile
import zlib
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path, PurePosixPath
from typing import Iterator, Sequence
from urllib.parse import unquote, urlsplit

import fmpy
from lxml import etree

from hybridsim.errors import SSPError
from hybridsim.ssp import NS
from hybridsim.ssp.model import (Component, Connection, Connector, ParameterSet, ParameterValue,
                                 SystemDescription)
from hybridsim.tempfiles import run_folder
from hybridsim.units import Unit, UnitError

__all__ = ["open_system", "read_ssd", "read_ssv", "parse_validated", "check_zip",
           "extract_zip", "NS", "SCHEMA_DIR", "MAX_EXTRACTED_BYTES", "MAX_MEMBERS"]

SCHEMA_DIR = Path(fmpy.__file__).parent / "ssp" / "schema"
_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")
#: Limits on what an archive (.ssp, or an .fmu inside one) may unpack to. Our largest archive
#: holds 8 members and 3.5 MB; a modal data file of a thousand modes is a few MB.
MAX_EXTRACTED_BYTES = 1 << 30
MAX_MEMBERS = 4096


# no entity expansion, no network, no DTD: an SSP file is plain XML
_PARSER = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False)


@lru_cache(maxsize=None)
def _schema(name: str) -> etree.XMLSchema:
    return etree.XMLSchema(etree.parse(str(SCHEMA_DIR / name)))


def parse_validated(path: Path, schema: str, shown: str | None = None) -> etree._ElementTree:
    """Parses an SSP file and checks it against an SSP 1.0 schema; errors name file and line."""
    shown = shown or str(path)
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise SSPError(shown, None, f"cannot be read: {e.strerror or e}") from None
    try:
        tree = etree.ElementTree(etree.fromstring(data, _PARSER))
    except etree.XMLSyntaxError as e:
        raise SSPError(shown, e.lineno, f"is not well-formed XML: {e.msg}") from None
    if tree.docinfo.doctype:
        raise SSPError(shown, 1, "has a DOCTYPE: SSP files have none, and its entities could "
                       "read other files")
    validator = _schema(schema)
    if not validator.validate(tree):
        first, *rest = validator.error_log
        more = "".join(f"\n  {shown}:{e.line}: {e.message}" for e in rest[:9])
        raise SSPError(shown, first.line, f"does not conform to the SSP 1.0 schema ({schema}): "
                       f"{first.message}{more}")
    return tree


def check_zip(zf: zipfile.ZipFile, shown: str) -> None:
    """Refuses an archive that would unpack to more than the limits, or outside its folder."""
    members = zf.infolist()
    if len(members) > MAX_MEMBERS:
        raise SSPError(shown, None, f"has {len(members)} members, more than the {MAX_MEMBERS} "
                       "an SSP archive or FMU may hold here (a damaged or hostile archive?)")
    total = sum(m.file_size for m in members)
    if total > MAX_EXTRACTED_BYTES:
        raise SSPError(shown, None, f"would unpack to {total / 2 ** 20:.0f} MiB, more than the "
                       f"{MAX_EXTRACTED_BYTES / 2 ** 20:.0f} MiB limit (a ZIP bomb?)")
    for m in members:
        p = PurePosixPath(m.filename.replace("\\", "/"))
        if p.is_absolute() or ".." in p.parts or (p.parts and ":" in p.parts[0]):
            raise SSPError(shown, None, f"member '{m.filename}' would be unpacked outside the "
                           "archive's folder")


def extract_zip(path: Path, folder: Path, shown: str) -> None:
    """Unpacks a ZIP archive (an .ssp or an .fmu) within the limits, or raises SSPError."""
    try:
        with zipfile.ZipFile(path) as zf:
            check_zip(zf, shown)
            zf.extractall(folder)
    except zipfile.BadZipFile as e:
        raise SSPError(shown, None, f"is not a valid ZIP archive ({e})") from None
    except (zlib.error, EOFError, RuntimeError, NotImplementedError, ValueError) as e:
        raise SSPError(shown, None, f"cannot be unpacked: a damaged member ({e})") from None
    except OSError as e:   # strerror only: the full message names the temporary folder
        raise SSPError(shown, None, f"cannot be unpacked: {e.strerror or type(e).__name__}") \
            from None


def _is_file(path: Path) -> bool:
    try:
        return path.is_file()
    except OSError:   # a name too long for the file system, say: not a file there
        return False


@dataclass(frozen=True)
class _Locator:
    """Where the references of one SSD are resolved."""
    base: Path                     # the SSD's folder (an archive's unpacked root)
    search: tuple[Path, ...]       # folders given by the caller, searched by file name
    archive: str | None = None     # the archive as messages cite it

    def shown(self, file: Path) -> str:
        if self.archive is not None and file.is_relative_to(self.base):
            return f"{self.archive}!/{file.relative_to(self.base).as_posix()}"
        return str(file)

    def find(self, reference: str, shown: str, line: int | None) -> tuple[Path, str] | None:
        """(file, shown name) of a relative reference, or None if it is not found."""
        parts = urlsplit(reference)
        path = unquote(parts.path)
        ref = PurePosixPath(path)
        if (parts.scheme or parts.netloc or ref.is_absolute() or ".." in ref.parts
                or "\\" in path or not path):
            raise SSPError(shown, line, f"'{reference}' is not a relative reference below the "
                           f"{'archive root' if self.archive else 'SSD folder'} (absolute "
                           "paths, URI schemes and '..' are refused)")
        candidates = [self.base / ref]
        if self.archive is None:
            candidates.append(self.base / "parameters" / ref.name)
        candidates += [d / ref.name for d in self.search]
        file = next((c for c in candidates if _is_file(c)), None)
        return None if file is None else (file, self.shown(file))

    def where(self) -> str:
        here = [self.archive] if self.archive else [str(self.base), str(self.base / "parameters")]
        return "in " + ", ".join(here + [str(d) for d in self.search])


def _units(root: etree._Element, path: str, shown: str) -> dict[str, Unit]:
    units = {}
    for u in root.iterfind(path, NS):
        b = u.find("ssc:BaseUnit", NS)
        try:
            units[u.get("name")] = Unit.from_attributes(u.get("name"),
                                                        dict(b.attrib) if b is not None else {})
        except UnitError as e:
            raise SSPError(shown, u.sourceline, str(e)) from None
    return units


def _value(element: etree._Element, shown: str) -> ParameterValue:
    """An ssv:Parameter with its typed child, its value read by the SSV type."""
    name = element.get("name")
    for child in element:
        if not isinstance(child.tag, str):
            continue
        kind = etree.QName(child).localname
        if kind not in _TYPES:
            continue
        if kind == "Binary":
            raise SSPError(shown, child.sourceline, f"parameter '{name}': Binary values are not "
                           "supported (no unit has a Binary variable)")
        raw = (child.get("value") or "").strip()
        value: float | int | bool | str
        try:
            if kind == "Real":
                value = float(raw)
                if not math.isfinite(value):
                    raise ValueError(raw)
            elif kind == "Integer":
                value = int(raw)
            elif kind == "Boolean":
                if raw not in ("true", "false", "1", "0"):
                    raise ValueError(raw)
                value = raw in ("true", "1")
            else:   # String; Enumeration by its item name
                value = child.get("value") or ""
        except (TypeError, ValueError):
            what = "a finite Real" if kind == "Real" else f"an {kind}" if kind == "Integer" \
                else f"a {kind} (true, false, 1 or 0)"
            raise SSPError(shown, child.sourceline,
                           f"parameter '{name}': {raw!r} is not {what}") from None
        return ParameterValue(name, kind, value, child.get("unit"), child.sourceline)
    raise SSPError(shown, element.sourceline, f"parameter '{name}' has no value")


def read_ssv(path: Path, shown: str | None = None) -> ParameterSet:
    """Reads a parameter set (.ssv)."""
    shown = shown or str(path)
    root = parse_validated(path, "SystemStructureParameterValues.xsd", shown).getroot()
    units = _units(root, "ssv:Units/ssc:Unit", shown)
    values = [_value(p, shown) for p in root.iterfind("ssv:Parameters/ssv:Parameter", NS)]
    return ParameterSet(root.get("name"), Path(path), tuple(values), shown, units)


def _bindings(element: etree._Element, where: _Locator,
              shown: str) -> list[tuple[ParameterSet, str]]:
    """Parameter sets bound at this element, each with its name prefix."""
    out = []
    for b in element.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        source = b.get("source")
        if source is None:
            raise SSPError(shown, b.sourceline, "inline parameter values are not supported: "
                           "put them in an .ssv file and reference it with source=")
        if b.find("ssd:ParameterMapping", NS) is not None:
            raise SSPError(shown, b.sourceline, "ParameterMapping is not supported: name the "
                           "parameters as the FMU variables")
        if b.get("sourceBase", "SSD") != "SSD":
            raise SSPError(shown, b.sourceline, "sourceBase='component' is not supported: "
                           "reference the parameter set relative to the SSD")
        found = where.find(source, shown, b.sourceline)
        if found is None:
            raise SSPError(shown, b.sourceline, f"parameter set '{source}' not found "
                           f"({where.where()})")
        out.append((read_ssv(*found), b.get("prefix", "")))
    return out


def _connector(c: etree._Element, shown: str) -> Connector:
    kind = c.get("kind")
    typed = [t for t in c if isinstance(t.tag, str) and etree.QName(t).localname in _TYPES]
    if not typed:
        raise SSPError(shown, c.sourceline, f"connector '{c.get('name')}' has no type: give it "
                       "a child such as <ssc:Real unit=\"m\"/>")
    t = typed[0]
    return Connector(c.get("name"), kind, etree.QName(t).localname, t.get("unit"), c.sourceline)


def _finite(element: etree._Element, attribute: str, default: float, shown: str) -> float:
    value = float(element.get(attribute, default))
    if not math.isfinite(value):
        raise SSPError(shown, element.sourceline, f"{attribute}={element.get(attribute)!r}: "
                       "must be a finite number")
    return value


def read_ssd(path: Path, search: Sequence[Path] = (), shown: str | None = None,
             archive: str | None = None) -> SystemDescription:
    """Reads a system structure description; FMUs and parameter sets must be found.
    `archive`: the archive the SSD was unpacked from (at its root), as messages cite it."""
    path = Path(path)
    shown = shown or str(path)
    root = parse_validated(path, "SystemStructureDescription.xsd", shown).getroot()
    where = _Locator(path.parent, tuple(Path(s) for s in search), archive)
    system = root.find("ssd:System", NS)
    components: dict[str, Component] = {}
    for el in system.iterfind("ssd:Elements/*", NS):
        tag = etree.QName(el).localname
        name = el.get("name")
        if tag != "Component":
            raise SSPError(shown, el.sourceline, f"element '{name}' is a {tag}: hybridsim runs one "
                           "flat system of FMU components")
        kind = el.get("type", "application/x-fmu-sharedlibrary")
        if kind != "application/x-fmu-sharedlibrary":
            raise SSPError(shown, el.sourceline, f"component '{name}' has type '{kind}'; only "
                           "FMUs (application/x-fmu-sharedlibrary) are supported")
        if name in components:
            raise SSPError(shown, el.sourceline, f"component name '{name}' is used twice")
        source = el.get("source")
        found = where.find(source, shown, el.sourceline)
        if found is None:
            hint = "pack it into the archive" if archive else \
                "run 'make fmus' and add the folder of the built FMUs to the search folders"
            raise SSPError(shown, el.sourceline, f"component '{name}': FMU '{source}' not found "
                           f"({where.where()}); {hint}, or fix the source attribute")
        connectors = {}
        for c in el.iterfind("ssd:Connectors/ssd:Connector", NS):
            conn = _connector(c, shown)
            if conn.name in connectors:
                raise SSPError(shown, c.sourceline, f"connector '{name}.{conn.name}' appears twice")
            connectors[conn.name] = conn
        comp = Component(name, found[0], connectors, line=el.sourceline, shown_source=found[1])
        for pset, prefix in _bindings(el, where, shown):
            comp.parameter_sets.append(_prefixed(pset, prefix))
        components[name] = comp

    # system-level bindings: names are "<component>.<variable>" after the prefix
    for pset, prefix in _bindings(system, where, shown):
        for p in pset.parameters:
            full = prefix + p.name
            comp_name, _, var = full.partition(".")
            if comp_name not in components or not var:
                raise SSPError(pset.shown, p.line, f"parameter '{full}' names no component of "
                               f"the system {system.get('name')} (bound in {shown}:"
                               f"{system.sourceline})")
            components[comp_name].parameter_sets.append(_renamed(pset, p, var))

    connections = []
    for c in system.iterfind("ssd:Connections/ssd:Connection", NS):
        factor, offset = 1.0, 0.0
        lt = c.find("ssc:LinearTransformation", NS)
        if lt is not None:
            factor, offset = (_finite(lt, "factor", 1.0, shown), _finite(lt, "offset", 0.0, shown))
        elif any(isinstance(x.tag, str) for x in c):
            raise SSPError(shown, c.sourceline, "only the LinearTransformation of a connection "
                           "is supported")
        conn = Connection(c.get("startElement", ""), c.get("startConnector"),
                          c.get("endElement", ""), c.get("endConnector"), factor, offset,
                          c.sourceline)
        for element, connector in ((conn.start_element, conn.start_connector),
                                   (conn.end_element, conn.end_connector)):
            if element not in components:
                raise SSPError(shown, c.sourceline, f"connection {conn.name}: no component "
                               f"'{element}' (system-level connectors are not supported)")
            if connector not in components[element].connectors:
                raise SSPError(shown, c.sourceline, f"connection {conn.name}: component "
                               f"'{element}' has no connector '{connector}'")
        connections.append(conn)

    units = _units(root, "ssd:Units/ssc:Unit", shown)
    start, stop = 0.0, None
    de = root.find("ssd:DefaultExperiment", NS)
    if de is not None:
        start = _finite(de, "startTime", 0.0, shown)
        stop = _finite(de, "stopTime", 0.0, shown) if de.get("stopTime") is not None else None
    return SystemDescription(root.get("name"), path, components, connections, units, start, stop,
                             shown)


def _prefixed(pset: ParameterSet, prefix: str) -> ParameterSet:
    if not prefix:
        return pset
    return replace(pset, parameters=tuple(replace(p, name=prefix + p.name)
                                          for p in pset.parameters))


def _renamed(pset: ParameterSet, p: ParameterValue, name: str) -> ParameterSet:
    """A set of the one value p, under another name (a system-level binding's component)."""
    return replace(pset, parameters=(replace(p, name=name),))


@contextlib.contextmanager
def open_system(path: str | Path, search: Sequence[Path] = ()) -> Iterator[SystemDescription]:
    """Opens an .ssd, or an .ssp archive (unpacked for the duration of the block). `search`:
    folders where references not found in the archive (or beside the SSD) are looked up."""
    path = Path(path)
    if not path.is_file():
        raise SSPError(str(path), None, "no such file" if not path.exists() else "not a file")
    if path.suffix.lower() == ".ssp":
        folder = run_folder("ssp")  # named for the process: a killed run's is removed later
        try:
            extract_zip(path, folder.path, str(path))
            ssd = folder.path / "SystemStructure.ssd"
            if not ssd.is_file():
                raise SSPError(str(path), None, "holds no SystemStructure.ssd at its root")
            yield read_ssd(ssd, search, shown=f"{path}!/SystemStructure.ssd", archive=str(path))
        finally:
            folder.cleanup()
    else:
        yield read_ssd(path, search)
