"""Convert a trainbridge ``system.ssp`` into a CoFmuPy 1.0 JSON configuration.

CoFmuPy 1.0 reads no SSP: it takes a JSON file with ``fmus`` (``id``, ``path``,
``initialization``), ``connections`` (``source``/``target`` with ``id`` and ``variable``) and the
global settings ``cosim_method`` (``jacobi`` or ``gauss_seidel``) and ``iterative``. This module
turns the SSD of our archive into that file:

* each component becomes an FMU entry; its FMU is extracted from the archive (CoFmuPy loads
  ``.fmu`` files by path);
* the parameter bindings become ``initialization`` values. CoFmuPy sets every value with
  ``setReal``, so a Real binding is passed on, while an Integer or Boolean binding (``preset``,
  ``damping_case``, ``use_rayleigh``) must equal the FMU's start value (our builds bake the
  scenario's values in as start values) and is then left to the FMU; any other value cannot be set
  through CoFmuPy and is refused;
* CoFmuPy starts every input at 0, not at its start value, so each *unconnected* Real input gets
  its start value (an unused bridge slot's ``x[k]`` stays off the deck);
* the SSD's connections are copied one to one.

The default experiment (stop time, and the step from the OSP annotation) is returned beside the
configuration: CoFmuPy takes the step and the end time as arguments of ``run_simulation``.

Only the standard library is used, so the module runs in CoFmuPy's own environment as well as
in the project's. Command line::

    python benchmarks/ssp_to_cofmupy.py system.ssp --out DIR [--method gauss_seidel]

writes ``DIR/config.json``, ``DIR/experiment.json`` and the FMUs into ``DIR/fmus/``.
"""
from __future__ import annotations

import argparse
import json
import logging
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

log = logging.getLogger(__name__)

SSD = "{http://ssp-standard.org/SSP1/SystemStructureDescription}"
SSV = "{http://ssp-standard.org/SSP1/SystemStructureParameterValues}"
OSP = "{https://opensimulationplatform.com/SSP/OSPAnnotations}"
_CASTS = {"Real": float, "Integer": int, "Boolean": lambda s: str(s).lower() in ("true", "1")}


@dataclass(frozen=True)
class Binding:
    """A parameter value bound to a component in the SSD: FMU variable name, type, value."""

    name: str
    type: str
    value: float | int | bool


@dataclass(frozen=True)
class SspComponent:
    """One component of the SSD: instance name, FMU path in the archive, parameter bindings."""

    name: str
    source: str
    bindings: tuple[Binding, ...]


@dataclass(frozen=True)
class SspSystem:
    """What the converter needs of an SSD: components, connections, default experiment (s)."""

    components: tuple[SspComponent, ...]
    connections: tuple[tuple[str, str, str, str], ...]
    start_time: float
    stop_time: float | None
    step_size: float | None


@dataclass(frozen=True)
class FmuVariable:
    """A scalar variable of a ``modelDescription.xml``: type, causality and start value."""

    type: str
    causality: str
    start: float | int | bool | None


def _bindings(component: ElementTree.Element) -> tuple[Binding, ...]:
    out = []
    for par in component.iter(f"{SSV}Parameter"):
        for typ, cast in _CASTS.items():
            el = par.find(f"{SSV}{typ}")
            if el is not None:
                out.append(Binding(par.get("name"), typ, cast(el.get("value"))))
    return tuple(out)


def read_ssd(text: str) -> SspSystem:
    """Parse the text of a ``SystemStructure.ssd`` (SSP 1.0, one flat system)."""
    root = ElementTree.fromstring(text)
    comps = tuple(SspComponent(c.get("name"), c.get("source"), _bindings(c))
                  for c in root.iter(f"{SSD}Component"))
    cons = tuple((c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
                 for c in root.iter(f"{SSD}Connection"))
    exp = root.find(f"{SSD}DefaultExperiment")
    start, stop, step = 0.0, None, None
    if exp is not None:
        start = float(exp.get("startTime", 0.0))
        stop = float(exp.get("stopTime")) if exp.get("stopTime") is not None else None
        algo = exp.find(f".//{OSP}FixedStepAlgorithm")
        step = float(algo.get("baseStepSize")) if algo is not None else None
    return SspSystem(comps, cons, start, stop, step)


def read_model_variables(fmu: Path) -> dict[str, FmuVariable]:
    """Variables of an FMU (FMI 2.0) by name, from its ``modelDescription.xml``."""
    with zipfile.ZipFile(fmu) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    out = {}
    for sv in root.iter("ScalarVariable"):
        for typ, cast in _CASTS.items():
            el = sv.find(typ)
            if el is not None:
                start = cast(el.get("start")) if el.get("start") is not None else None
                out[sv.get("name")] = FmuVariable(typ, sv.get("causality", "local"), start)
    return out


def initialization(comp: SspComponent, variables: dict[str, FmuVariable], connected: set[str]) -> dict[str, float]:
    """CoFmuPy ``initialization`` values of one component (all set with ``setReal``).

    Raises ``ValueError`` for an Integer or Boolean binding that differs from the FMU's start
    value: CoFmuPy could not set it.
    """
    init: dict[str, float] = {}
    for b in comp.bindings:
        if b.type == "Real":
            init[b.name] = float(b.value)
        elif variables[b.name].start != b.value:
            raise ValueError(f"{comp.name}.{b.name} = {b.value!r} ({b.type}) differs from the FMU's start value "
                             f"{variables[b.name].start!r}; CoFmuPy sets values with setReal only")
        else:
            log.info("%s.%s = %r (%s): left to the FMU's start value", comp.name, b.name, b.value, b.type)
    for name, var in variables.items():
        if var.causality == "input" and var.type == "Real" and name not in connected and var.start is not None:
            init[name] = float(var.start)
    return init


def convert(ssp: Path, out: Path, method: str = "gauss_seidel") -> tuple[dict, dict]:
    """Write the FMUs of ``ssp`` into ``out/fmus`` and return (CoFmuPy configuration, experiment).

    Parameters
    ----------
    ssp : Path
        A ``system.ssp`` archive written by ``trainbridge fmus build``.
    out : Path
        Folder for the extracted FMUs (``out/fmus/<component>.fmu``).
    method : {"gauss_seidel", "jacobi"}
        CoFmuPy's ``cosim_method``; the loop is always solved iteratively (``iterative``).

    Returns
    -------
    config : dict
        The JSON configuration (absolute FMU paths).
    experiment : dict
        ``start_time``, ``stop_time`` and ``step_size`` in s, from the SSD's default experiment.
    """
    fmu_dir = out / "fmus"
    fmu_dir.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(ssp) as z:
        system = read_ssd(z.read("SystemStructure.ssd").decode("utf-8"))
        fmus = []
        for comp in system.components:
            path = fmu_dir / f"{comp.name}.fmu"
            path.write_bytes(z.read(comp.source))
            connected = {c[3] for c in system.connections if c[2] == comp.name}
            init = initialization(comp, read_model_variables(path), connected)
            fmus.append({"id": comp.name, "path": str(path.resolve()), "initialization": init})
    connections = [{"source": {"id": a, "variable": av}, "target": {"id": b, "variable": bv}}
                   for a, av, b, bv in system.connections]
    config = {"fmus": fmus, "connections": connections, "cosim_method": method, "iterative": True}
    experiment = {"start_time": system.start_time, "stop_time": system.stop_time, "step_size": system.step_size}
    return config, experiment


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("ssp", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--method", default="gauss_seidel", choices=("gauss_seidel", "jacobi"))
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    config, experiment = convert(args.ssp, args.out, args.method)
    (args.out / "config.json").write_text(json.dumps(config, indent=2))
    (args.out / "experiment.json").write_text(json.dumps(experiment, indent=2))
    log.info("wrote %s (%d FMUs, %d connections)", args.out / "config.json", len(config["fmus"]),
             len(config["connections"]))


if __name__ == "__main__":
    main()
