"""SSP 1.0 system descriptions: ``SystemStructure.ssd`` and the ``.ssp`` archive.

The SSD lists every component with its FMU (``resources/<name>.fmu`` inside the archive), its
connectors, its parameter values (inline ``ssd:ParameterBindings`` holding an
``ssv:ParameterSet``) and the connections. The default experiment carries the OSP annotation
of a fixed-step algorithm, so libcosim (``CosimExecution.from_ssp_file``) runs the archive with the
intended step; FMPy reads the same file (:func:`fmpy_parameter_set` turns the inline bindings
into the parameter set that :func:`fmpy.ssp.simulation.simulate_ssp` expects).

Namespace prefixes are written literally (``ssd:``, ``ssc:``, ``ssv:``, ``osp:``): libcosim's
parser matches element names with their prefixes.
"""
from __future__ import annotations

import logging
import os
import tempfile
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from xml.dom import minidom
from xml.etree.ElementTree import Element, SubElement, tostring

from .interface import RAIL_SIGNALS, WHEEL_SIGNALS

log = logging.getLogger(__name__)

NAMESPACES = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "https://opensimulationplatform.com/SSP/OSPAnnotations",
}
_TYPES = ("Real", "Integer", "Boolean")


@dataclass(frozen=True)
class Connector:
    """A component's connector: an FMU variable, its kind (``input``/``output``) and type."""

    name: str
    kind: str
    type: str = "Real"

    def __post_init__(self) -> None:
        if self.kind not in ("input", "output", "parameter", "calculatedParameter"):
            raise ValueError(f"connector {self.name!r}: kind {self.kind!r} is not an SSP connector kind")
        if self.type not in _TYPES:
            raise ValueError(f"connector {self.name!r}: type {self.type!r}, expected one of {_TYPES}")


@dataclass(frozen=True)
class Parameter:
    """A parameter value bound to a component (the FMU variable's name, type and value)."""

    name: str
    type: str
    value: float | int | bool

    def text(self) -> str:
        if self.type == "Real":
            return repr(float(self.value))
        if self.type == "Integer":
            return str(int(self.value))
        return "true" if bool(self.value) else "false"


@dataclass(frozen=True)
class Component:
    """One FMU instance: ``name`` (unique in the system) and ``source`` (path in the archive)."""

    name: str
    source: str
    connectors: tuple[Connector, ...] = ()
    parameters: tuple[Parameter, ...] = ()


@dataclass(frozen=True)
class Connection:
    """``start_element.start_connector`` (an output) feeds ``end_element.end_connector`` (an input)."""

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str


@dataclass(frozen=True)
class System:
    """A flat system of components and connections with its default experiment (s)."""

    name: str
    components: tuple[Component, ...]
    connections: tuple[Connection, ...]
    start_time: float = 0.0
    stop_time: float | None = None
    step_size: float | None = None
    description: str = ""
    files: Mapping[str, Path] = field(default_factory=dict)

    def check(self) -> None:
        """Raise ``ValueError`` for duplicate names or connections to undeclared connectors."""
        names = [c.name for c in self.components]
        if len(set(names)) != len(names):
            raise ValueError(f"component names must be unique, got {names}")
        kinds = {(c.name, k.name): k.kind for c in self.components for k in c.connectors}
        for con in self.connections:
            a = kinds.get((con.start_element, con.start_connector))
            b = kinds.get((con.end_element, con.end_connector))
            if a != "output" or b != "input":
                raise ValueError(f"connection {con.start_element}.{con.start_connector} -> "
                                 f"{con.end_element}.{con.end_connector}: expected a declared output feeding a "
                                 f"declared input, got kinds {a!r} -> {b!r}")


def system_structure(system: System) -> str:
    """The ``SystemStructure.ssd`` text of ``system`` (SSP 1.0)."""
    system.check()
    root = Element("ssd:SystemStructureDescription", {
        "xmlns:ssd": NAMESPACES["ssd"], "xmlns:ssc": NAMESPACES["ssc"], "xmlns:ssv": NAMESPACES["ssv"],
        "xmlns:osp": NAMESPACES["osp"], "version": "1.0", "name": system.name,
        "generationTool": "trainbridge"})
    sys_el = SubElement(root, "ssd:System", {"name": system.name, **({"description": system.description}
                                                                     if system.description else {})})
    elements = SubElement(sys_el, "ssd:Elements")
    for comp in system.components:
        c = SubElement(elements, "ssd:Component", {"name": comp.name, "type": "application/x-fmu-sharedlibrary",
                                                   "source": comp.source})
        if comp.connectors:
            cons = SubElement(c, "ssd:Connectors")
            for k in comp.connectors:
                SubElement(SubElement(cons, "ssd:Connector", {"name": k.name, "kind": k.kind}), f"ssc:{k.type}")
        if comp.parameters:
            binding = SubElement(SubElement(c, "ssd:ParameterBindings"), "ssd:ParameterBinding")
            pset = SubElement(SubElement(binding, "ssd:ParameterValues"), "ssv:ParameterSet",
                              {"version": "1.0", "name": f"{comp.name}_parameters"})
            params = SubElement(pset, "ssv:Parameters")
            for p in comp.parameters:
                SubElement(SubElement(params, "ssv:Parameter", {"name": p.name}), f"ssv:{p.type}",
                           {"value": p.text()})
    if system.connections:
        cons = SubElement(sys_el, "ssd:Connections")
        for con in system.connections:
            SubElement(cons, "ssd:Connection", {
                "startElement": con.start_element, "startConnector": con.start_connector,
                "endElement": con.end_element, "endConnector": con.end_connector})
    exp = {"startTime": repr(float(system.start_time))}
    if system.stop_time is not None:
        exp["stopTime"] = repr(float(system.stop_time))
    de = SubElement(root, "ssd:DefaultExperiment", exp)
    if system.step_size is not None:
        ann = SubElement(SubElement(de, "ssd:Annotations"), "ssc:Annotation", {"type": "com.opensimulationplatform"})
        SubElement(SubElement(ann, "osp:Algorithm"), "osp:FixedStepAlgorithm",
                   {"baseStepSize": repr(float(system.step_size))})
    pretty = minidom.parseString(tostring(root, encoding="unicode")).toprettyxml(indent="  ", encoding="UTF-8")
    return pretty.decode("utf-8")


def write_ssp(system: System, path: Path) -> Path:
    """Write ``system`` as an ``.ssp`` archive: ``SystemStructure.ssd`` plus ``system.files``.

    ``system.files`` maps archive names (e.g. ``resources/TrainbridgeBridge.fmu``) to files on
    disk; every component's ``source`` must be among them. Written atomically.
    """
    path = Path(path)
    missing = sorted({c.source for c in system.components} - set(system.files))
    if missing:
        raise ValueError(f"component sources {missing} are not among the files to pack {sorted(system.files)}")
    text = system_structure(system)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name, suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED) as zf:
            zf.writestr("SystemStructure.ssd", text)
            for arcname, src in sorted(system.files.items()):
                zf.write(src, arcname=arcname)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    log.info("wrote %s (%d components, %d connections)", path, len(system.components), len(system.connections))
    return path


def fmpy_parameter_set(ssp_path: Path):
    """The components' inline parameter bindings as one FMPy ``ParameterSet``.

    FMPy's :func:`~fmpy.ssp.simulation.simulate_ssp` does not apply the SSD's bindings itself;
    it takes a parameter set whose names are ``<component>.<variable>``.
    """
    from fmpy.ssp.ssd import Parameter as FmpyParameter
    from fmpy.ssp.ssd import ParameterSet, read_ssd

    ssd = read_ssd(str(ssp_path))
    out = ParameterSet(name="bindings")
    for comp in _components(ssd.system):
        for binding in comp.parameterBindings:
            for pset in binding.parameterValues:
                for p in pset.parameters:
                    value = p.value
                    if p.type == "Boolean":  # FMPy's set_value compares with 0.0
                        value = 1.0 if str(value).lower() in ("true", "1") else 0.0
                    out.parameters.append(FmpyParameter(name=f"{comp.name}.{p.name}", type=p.type, value=value))
    return out


def _components(system) -> Iterable:
    for el in system.elements:
        if hasattr(el, "elements"):
            yield from _components(el)
        elif hasattr(el, "source"):
            yield el


def connect_slots(vehicle: str, bridge: str, axle_slots: Sequence[tuple[int, int]]) -> list[Connection]:
    """Connections of one vehicle's axles ``i`` to bridge slots ``k`` (pairs ``(i, k)``, 1-based).

    Vehicle ``x, v, F`` feed the bridge slot's inputs; the bridge's ``z, zd`` feed the axle
    (:data:`~trainbridge.fmus.interface.WHEEL_SIGNALS`, :data:`~trainbridge.fmus.interface.RAIL_SIGNALS`).
    """
    out = []
    for i, k in axle_slots:
        out += [Connection(vehicle, f"{q}[{i}]", bridge, f"{q}[{k}]") for q in WHEEL_SIGNALS]
        out += [Connection(bridge, f"{q}[{k}]", vehicle, f"{q}[{i}]") for q in RAIL_SIGNALS]
    return out
