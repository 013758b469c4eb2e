"""Independent check of a bridge file's natural frequencies in OpenSees (OpenSeesPy).

Builds the bridge of a trainbridge bridge file (schema version 1, JSON or TOML) in OpenSeesPy,
computes its 10 lowest natural frequencies and compares them with trainbridge's; exits 1 if any
pair differs by more than 1 %.

Run (OpenSeesPy in the environment, see ``benchmarks/requirements-opensees.txt``)::

    python benchmarks/opensees_bridge.py examples/bridges/fan_100_250_100.json --trainbridge

``--trainbridge`` computes trainbridge's frequencies in this process: trainbridge reads the file
through a scenario with ``[bridge] file = ...`` (its own checks apply). Without it the reference
frequencies and the dead-load state come from the file's ``results``, as written by
``trainbridge bridge export examples/bridges/fan_passage.toml --out fan.json``; the cables'
unstressed lengths then follow from the file's pretensions or, where they are ``"find"``, from
the exported dead-load tensions and displacements. ``--tolerance`` sets the accepted relative
difference (default 0.01). OpenSees is a benchmark-only requirement; its Linux wheel needs the
system BLAS and LAPACK (Debian: ``apt-get install libblas3 liblapack3``).

Two comparisons are made:

``linear``
    The unloaded linear model: no dead load, no geometric stiffness, cables as straight bars at
    their material modulus ``E``. Against trainbridge's ``linearise(structure, None)``.
``dead load``
    The model linearised about the dead-load state under self weight and cable pretensions,
    with the geometric stiffness of the dead-load forces and cables at the Ernst modulus. The
    cable pretensions are an input here (trainbridge's fit for ``"find"``); the dead-load state
    itself is solved by OpenSees.

What the OpenSees model shares with trainbridge's, and what it does differently:

- Same: nodes, supports (``fix``) and ties (``equalDOF``, tied DOFs follow the master node);
  beams are Euler-Bernoulli (``elasticBeamColumn``) with the consistent mass of the cubic
  Hermite beam (``-cMass``; the same 6 x 6 matrix); cables are single bars with half their mass
  lumped at each end in both directions (``-rho``, lumped); self weight with ``g = 9.81 m/s^2``
  as uniform member loads (``eleLoad -beamUniform`` on beams; half the cable weight at each end);
  a cable's pretension is its force at the undeformed chord length, which fixes its unstressed
  length; the Ernst modulus ``E_eq = E / (1 + (w L_h)^2 E A / (12 T^3))`` with ``w`` the cable
  weight per length, ``L_h`` the horizontal projection of the deformed chord and ``T`` the
  prevailing tension.
- Different: (1) Dead-load solve. OpenSees does its own Newton-Raphson under self weight with
  corotational beams (``Corotational`` transformation) and corotational bars (``corotTruss``)
  whose material is linear elastic with an initial strain (``InitStrainMaterial``). OpenSees has
  no tension-dependent Ernst material, so the cable modulus is updated by a fixed-point loop
  around complete static solves (``E`` of each cable set to ``E_eq`` at the previous solve's
  tension, and the initial strain so that the strain is the one on the unstressed length) until
  the moduli stop changing; trainbridge solves the secant law ``N = E_eq(N) A strain`` inside its
  Newton iteration. Both end at the same state. (2) Geometric stiffness of beams. OpenSees'
  corotational transformation gives the chord-rotation (string) term ``N/l`` plus the end-moment
  coupling terms; trainbridge uses the consistent geometric stiffness of the Hermite beam
  (``N/30L [36, 3L, 4L^2 ...]``) without moment terms. They differ within each element, by a
  little for beams of 2 to 5 m. Bars: both ``N/l (I - e e^T)``. (3) Mass geometry. OpenSees
  forms the mass in the initial geometry, trainbridge in the deformed dead-load geometry (the
  dead-load displacements are centimetres over elements of metres).

Measured on ``fan_100_250_100.json`` (examples/bridges/make_fan_bridge.py; 153 nodes, 198
elements, 48 cables), both with ``--trainbridge`` and from the exported file:

- linear: the 10 frequencies (0.4868 .. 3.6324 Hz) agree to all six printed decimals
  (below 5e-6 %): the same matrices.
- dead load: 0.4845 .. 3.5977 Hz, OpenSees lower by 0.0005 to 0.0098 %; OpenSees' dead-load
  cable tensions (1.11 .. 10.83 MN) within 0.0023 % of trainbridge's. Differences (2) and (3)
  are of that size: in trainbridge's own model, the mass formed in the initial geometry moves
  the 10 frequencies by -0.003 to -0.005 %, the string geometric stiffness for beams by +0.001
  to +0.002 %.
- What the check resolves: in trainbridge's model, dropping all geometric stiffness raises the
  10 frequencies by 0.18 to 0.64 %, dropping the cables' alone lowers them by up to 1.18 %
  (mode 1), and cables at ``E`` instead of the Ernst modulus raise them by 0.03 to 0.69 %. The
  1 % criterion alone would not notice any of these; the measured 0.01 % does
  (``--tolerance 0.001`` holds with a margin of ten).
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

G = 9.81  # m/s^2, trainbridge's default gravity
TOLERANCE = 0.01  # relative frequency difference allowed
N_MODES = 10
DOF = {"ux": 0, "uy": 1, "rz": 2}


@dataclass(frozen=True)
class BridgeFile:
    """A bridge file read into arrays (indices follow the file's order of nodes and elements).

    Attributes
    ----------
    name : str
    node_ids : list of int
        File ids of the nodes.
    coords : ndarray, shape (n_nodes, 2)
        x, y, m.
    conn : ndarray of int, shape (n_elements, 2)
        Node indices of each element.
    kind, group : tuple of str
    E, A, I, mass_per_length : ndarray
        Pa, m^2, m^4 (0 for cables), kg/m.
    cable_no : ndarray of int
        1-based cable number, 0 for beams.
    pretension : list
        Per element: the pretension in N, ``"find"``, or None for beams.
    supports : list of (int, tuple of bool)
        Node index and restrained (ux, uy, rz).
    ties : list of (int, int, tuple of int)
        Master and slave node indices and tied DOFs (0 ux, 1 uy, 2 rz).
    deck : list of int
        Element indices of the deck, along +x.
    sections : list of (str, int, float)
        Name, element index, position along the element.
    raw : dict
        The file's content.
    """

    name: str
    node_ids: list
    coords: np.ndarray
    conn: np.ndarray
    kind: tuple
    group: tuple
    E: np.ndarray
    A: np.ndarray
    I: np.ndarray  # noqa: E741
    mass_per_length: np.ndarray
    cable_no: np.ndarray
    pretension: list
    supports: list
    ties: list
    deck: list
    sections: list
    raw: dict

    @property
    def cables(self) -> list[int]:
        """Element indices of the cables (Python ints: OpenSeesPy refuses numpy integers as tags)."""
        return [int(e) for e in np.flatnonzero(self.cable_no > 0)]

    def chord(self, e: int, u: np.ndarray | None = None) -> tuple[float, float]:
        """Length (m) and horizontal projection (m) of element ``e``, deformed by ``u`` (n_nodes, 2)."""
        X = self.coords if u is None else self.coords + u
        d = X[self.conn[e, 1]] - X[self.conn[e, 0]]
        return float(np.hypot(d[0], d[1])), float(abs(d[0]))


def read_bridge(path: Path) -> BridgeFile:
    """Read a schema-1 bridge file (JSON, or TOML by its suffix).

    Only what this check needs is validated; trainbridge's own reader is the strict one.
    """
    text = path.read_text()
    if path.suffix.lower() == ".toml":
        import tomllib

        raw = tomllib.loads(text)
    else:
        raw = json.loads(text)
    if raw.get("schema") != "trainbridge.bridge" or raw.get("version") != 1:
        raise SystemExit(f"{path}: not a trainbridge bridge file of schema version 1")
    node_ids = [int(n["id"]) for n in raw["nodes"]]
    nidx = {n: k for k, n in enumerate(node_ids)}
    coords = np.array([[float(n["x"]), float(n["y"])] for n in raw["nodes"]])
    els = raw["elements"]
    eidx = {int(e["id"]): k for k, e in enumerate(els)}
    conn = np.array([[nidx[int(e["nodes"][0])], nidx[int(e["nodes"][1])]] for e in els], dtype=int)
    kind = tuple(e["kind"] for e in els)
    cable_no = np.zeros(len(els), dtype=int)
    count = 0
    for k, e in enumerate(els):
        if e["kind"] == "cable":
            count += 1
            cable_no[k] = int(e.get("cable_no", count))
    return BridgeFile(
        name=str(raw.get("name", path.stem)),
        node_ids=node_ids,
        coords=coords,
        conn=conn,
        kind=kind,
        group=tuple(str(e["group"]) for e in els),
        E=np.array([float(e["E"]) for e in els]),
        A=np.array([float(e["A"]) for e in els]),
        I=np.array([float(e.get("I", 0.0)) if e["kind"] == "beam" else 0.0 for e in els]),
        mass_per_length=np.array([float(e["mass_per_length"]) for e in els]),
        cable_no=cable_no,
        pretension=[e.get("pretension", "find") if e["kind"] == "cable" else None for e in els],
        supports=[(nidx[int(s["node"])], tuple(d in s["fixed"] for d in DOF)) for s in raw.get("supports", [])],
        ties=[(nidx[int(t["nodes"][0])], nidx[int(t["nodes"][1])], tuple(DOF[d] for d in t["dofs"]))
              for t in raw.get("ties", [])],
        deck=[eidx[int(e)] for e in raw.get("deck", [])],
        sections=[(str(s["name"]), eidx[int(s["element"])], float(s["xi"])) for s in raw.get("sections", [])],
        raw=raw,
    )


def ernst(E: float, w: float, H: float, A: float, T: float) -> float:
    """Ernst equivalent modulus, Pa.

    Parameters
    ----------
    E : float
        Cable modulus, Pa.
    w : float
        Weight per length, N/m.
    H : float
        Horizontal projection of the chord, m.
    A : float
        Area, m^2.
    T : float
        Tension, N (positive).
    """
    return E / (1.0 + (w * H) ** 2 * E * A / (12.0 * T**3))


def unstressed_from_pretension(bf: BridgeFile, pretension: dict[int, float]) -> dict[int, float]:
    """Unstressed length (m) per cable element from its force at the undeformed chord (N).

    At the undeformed chord length ``L`` the cable carries ``T``: ``T = E_eq(T) A (L - L0) / L0``.
    """
    out = {}
    for e, T in pretension.items():
        L, H = bf.chord(e)
        Eq = ernst(bf.E[e], bf.mass_per_length[e] * G, H, bf.A[e], T)
        out[e] = L / (1.0 + T / (Eq * bf.A[e]))
    return out


def unstressed_from_dead_load(bf: BridgeFile, tension: dict[int, float], u: np.ndarray) -> dict[int, float]:
    """Unstressed length (m) per cable element from its dead-load tension (N) and node displacements ``u`` (m)."""
    out = {}
    for e, N in tension.items():
        l, H = bf.chord(e, u)
        Eq = ernst(bf.E[e], bf.mass_per_length[e] * G, H, bf.A[e], N)
        out[e] = l / (1.0 + N / (Eq * bf.A[e]))
    return out


# --- OpenSees ---------------------------------------------------------------------------------

def _ops():
    try:
        import openseespy.opensees as ops
    except Exception as exc:  # the wheel raises RuntimeError when a system library is missing
        raise SystemExit(f"OpenSeesPy is not usable here ({exc}); see benchmarks/requirements-opensees.txt") from None
    return ops


def _build(ops, bf: BridgeFile, nonlinear: bool, cable_E: dict[int, float], eps0: dict[int, float]) -> None:
    """Define the model in a wiped OpenSees domain (tags: node index + 1, element index + 1).

    Parameters
    ----------
    nonlinear : bool
        Corotational beams and bars (for the dead-load state) or linear ones.
    cable_E : dict
        Modulus per cable element, Pa.
    eps0 : dict
        Initial strain per cable element (``nonlinear`` only), -.
    """
    ops.wipe()
    ops.model("basic", "-ndm", 2, "-ndf", 3)
    for k, (x, y) in enumerate(bf.coords):
        ops.node(k + 1, float(x), float(y))
    for n, fixed in bf.supports:
        ops.fix(n + 1, *[int(f) for f in fixed])
    for master, slave, dofs in bf.ties:
        ops.equalDOF(master + 1, slave + 1, *[d + 1 for d in dofs])
    ops.geomTransf("Corotational" if nonlinear else "Linear", 1)
    for e in range(len(bf.conn)):
        i, j = (int(n) + 1 for n in bf.conn[e])
        if bf.kind[e] == "beam":
            ops.element("elasticBeamColumn", e + 1, i, j, bf.A[e], bf.E[e], bf.I[e], 1,
                        "-mass", bf.mass_per_length[e], "-cMass")
        else:
            ops.uniaxialMaterial("Elastic", 2 * e + 1, cable_E[e])
            mat = 2 * e + 1
            if nonlinear:
                ops.uniaxialMaterial("InitStrainMaterial", 2 * e + 2, 2 * e + 1, eps0[e])
                mat = 2 * e + 2
            ops.element("corotTruss" if nonlinear else "Truss", e + 1, i, j, bf.A[e], mat,
                        "-rho", bf.mass_per_length[e])


def _gravity(ops, bf: BridgeFile) -> None:
    """Self weight as a load pattern: uniform member loads on beams, half the weight at each cable end."""
    ops.timeSeries("Linear", 1)
    ops.pattern("Plain", 1, 1)
    for e in range(len(bf.conn)):
        w = bf.mass_per_length[e] * G
        L, _ = bf.chord(e)
        i, j = bf.conn[e]
        if bf.kind[e] == "beam":
            c, s = (bf.coords[j] - bf.coords[i]) / L
            # (0, -w) in the element's axes: transverse -w c, axial -w s
            ops.eleLoad("-ele", e + 1, "-type", "-beamUniform", -w * c, -w * s)
        else:
            for n in (i, j):
                ops.load(int(n) + 1, 0.0, -0.5 * w * L, 0.0)


def _frequencies(ops, n_modes: int) -> np.ndarray:
    lam = np.array(ops.eigen("-fullGenLapack", n_modes))
    return np.sqrt(lam) / (2.0 * np.pi)


def opensees_linear(bf: BridgeFile, n_modes: int = N_MODES) -> np.ndarray:
    """Lowest natural frequencies (Hz) of the unloaded linear model (cables at ``E``)."""
    ops = _ops()
    _build(ops, bf, nonlinear=False, cable_E={e: bf.E[e] for e in bf.cables}, eps0={})
    ops.constraints("Transformation")
    ops.numberer("RCM")
    ops.system("FullGeneral")
    ops.algorithm("Linear")
    ops.integrator("LoadControl", 0.0)
    ops.analysis("Static")
    return _frequencies(ops, n_modes)


@dataclass(frozen=True)
class OpenSeesDeadLoad:
    """OpenSees' dead-load state and the frequencies about it.

    Attributes
    ----------
    frequencies_hz : ndarray
    tension : dict
        Cable tension per element index, N.
    displacement : ndarray, shape (n_nodes, 3)
        m, m, rad.
    loops : int
        Static solves of the Ernst-modulus fixed point.
    """

    frequencies_hz: np.ndarray
    tension: dict
    displacement: np.ndarray
    loops: int


def opensees_dead_load(bf: BridgeFile, L0: dict[int, float], n_modes: int = N_MODES,
                       max_loops: int = 20) -> OpenSeesDeadLoad:
    """Dead-load state under self weight with cables of unstressed length ``L0`` (m), then eigen.

    The Ernst modulus depends on the tension OpenSees' elastic material cannot follow: each loop
    is a complete static solve with every cable's modulus at the Ernst value of the previous
    loop's tension and initial strain ``l/L0 - l/L`` (so that the strain is measured on the
    unstressed length, as in trainbridge), until the moduli change by less than 1e-10.
    """
    ops = _ops()
    cab = list(bf.cables)
    u = np.zeros((len(bf.coords), 3))
    tension = {}
    Eq = {}
    for e in cab:  # first guess: the tension the unstressed length gives at the undeformed chord
        L, H = bf.chord(e)
        T = bf.E[e] * bf.A[e] * (L - L0[e]) / L0[e]
        Eq[e] = ernst(bf.E[e], bf.mass_per_length[e] * G, H, bf.A[e], T)
    for loop in range(1, max_loops + 1):
        eps0 = {}
        for e in cab:
            l, _ = bf.chord(e, u[:, :2])
            L, _ = bf.chord(e)
            eps0[e] = l / L0[e] - l / L
        _build(ops, bf, nonlinear=True, cable_E=Eq, eps0=eps0)
        _gravity(ops, bf)
        ops.constraints("Transformation")
        ops.numberer("RCM")
        ops.system("BandGeneral")
        ops.test("NormDispIncr", 1e-12, 50)
        ops.algorithm("Newton")
        steps = 10
        ops.integrator("LoadControl", 1.0 / steps)
        ops.analysis("Static")
        if ops.analyze(steps) != 0:
            raise SystemExit(f"OpenSees' dead-load analysis failed (loop {loop})")
        u = np.array([ops.nodeDisp(k + 1) for k in range(len(bf.coords))])
        change = 0.0
        for e in cab:
            tension[e] = float(ops.eleResponse(e + 1, "axialForce")[0])
            if not tension[e] > 0:
                raise SystemExit(f"cable {bf.cable_no[e]} is slack in OpenSees' dead-load state")
            _, H = bf.chord(e, u[:, :2])
            new = ernst(bf.E[e], bf.mass_per_length[e] * G, H, bf.A[e], tension[e])
            change = max(change, abs(new - Eq[e]) / bf.E[e])
            Eq[e] = new
        if change < 1e-10:
            break
    else:
        raise SystemExit(f"the Ernst-modulus loop did not settle in {max_loops} static solves")
    # the last solve used the moduli that its own tensions give: eigen about that state
    ops.loadConst("-time", 0.0)
    return OpenSeesDeadLoad(_frequencies(ops, n_modes), tension, u, loop)


# --- trainbridge ------------------------------------------------------------------------------

def trainbridge_reference(path: Path, bf: BridgeFile) -> dict:
    """trainbridge's frequencies (linear and about the dead load) and its cable pretensions.

    The bridge is read by trainbridge itself, through a scenario whose ``[bridge] file`` is
    ``path`` (its own checks apply: a bad file is refused there).

    Returns
    -------
    dict
        ``linear``, ``dead_load`` (Hz), ``pretension`` and ``tension`` (the fit's pretension and
        the dead-load tension per cable element, N), ``via`` (where they come from).
    """
    from trainbridge.models.bridge.linear import linearise
    from trainbridge.orchestrator import scenario as sc
    from trainbridge.orchestrator.factory import linear_bridge

    with tempfile.TemporaryDirectory() as tmp:
        toml = Path(tmp) / "check.toml"
        toml.write_text(f'name = "opensees_check"\n[bridge]\nfile = {json.dumps(str(path.resolve()))}\n'
                        '[train]\nspeed_kmh = 100.0\npreset = "locomotive"\n')
        scenario = sc.load(toml)
    bridge, state = linear_bridge(scenario.bridge, G, n_modes=N_MODES)
    lin = linearise(bridge.structure, None, n_modes=N_MODES)
    return {
        "linear": lin.frequencies_hz[:N_MODES],
        "dead_load": bridge.frequencies_hz[:N_MODES],
        "pretension": {e: float(state.pretension[e]) for e in bf.cables},
        "tension": {e: float(state.axial_force[e]) for e in bf.cables},
        "via": "trainbridge, scenario with [bridge] file",
    }


def file_reference(bf: BridgeFile) -> dict:
    """Reference frequencies and dead-load tensions from the file's ``results`` (``bridge export``).

    The export keys ``results.dead_load.axial_force`` by element id and ``displacement`` by node id
    of the same file. The cables' unstressed lengths come from their pretensions where the file
    gives them all (an exported file does), otherwise from the dead-load tensions and displacements.
    """
    res = bf.raw.get("results", {})
    if "frequencies_hz" not in res or "dead_load" not in res:
        raise SystemExit("the file has no results (frequencies_hz, dead_load): export it with "
                         "`trainbridge bridge export`, or pass --trainbridge")
    dl = res["dead_load"]
    eid = {int(e["id"]): k for k, e in enumerate(bf.raw["elements"])}
    nid = {n: k for k, n in enumerate(bf.node_ids)}
    u = np.zeros((len(bf.coords), 2))
    for n, d in dl["displacement"].items():
        u[nid[int(n)]] = d[:2]
    axial = {eid[int(e)]: float(v) for e, v in dl["axial_force"].items()}
    tension = {e: axial[e] for e in bf.cables}
    given = [bf.pretension[e] for e in bf.cables]
    if all(p != "find" for p in given):
        L0 = unstressed_from_pretension(bf, {e: float(bf.pretension[e]) for e in bf.cables})
        via = "the file's results; cables from the file's pretensions"
    else:
        L0 = unstressed_from_dead_load(bf, tension, u)
        via = "the file's results; cables from its dead-load tensions"
    return {"dead_load": np.array(res["frequencies_hz"][:N_MODES]), "linear": None, "tension": tension,
            "L0": L0, "via": via}


# --- report -----------------------------------------------------------------------------------

def compare(label: str, ref: np.ndarray, ops_f: np.ndarray, tolerance: float) -> float:
    """Print the two frequency lists and their relative differences; return the largest (-)."""
    rel = (ops_f - ref) / ref
    print(f"\n{label}: trainbridge vs OpenSees, {len(ref)} lowest modes")
    print(" mode  trainbridge Hz   OpenSees Hz   difference %")
    for k, (a, b, r) in enumerate(zip(ref, ops_f, rel), 1):
        print(f"{k:5d}  {a:14.6f}  {b:12.6f}  {100 * r:+12.5f}")
    worst = float(np.max(np.abs(rel)))
    print(f"largest |difference| {100 * worst:.5f} % (tolerance {100 * tolerance:g} %)")
    return worst


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Natural frequencies of a bridge file: OpenSees against trainbridge.")
    ap.add_argument("file", type=Path, help="bridge file (schema 1, JSON or TOML)")
    ap.add_argument("--trainbridge", action="store_true",
                    help="compute trainbridge's frequencies here instead of reading the file's results")
    ap.add_argument("--tolerance", type=float, default=TOLERANCE,
                    help=f"largest relative frequency difference accepted (default {TOLERANCE:g})")
    args = ap.parse_args(argv)
    bf = read_bridge(args.file)
    print(f"bridge {bf.name!r}: {len(bf.coords)} nodes, {len(bf.conn)} elements, {len(bf.cables)} cables")
    if args.trainbridge:
        ref = trainbridge_reference(args.file, bf)
        L0 = unstressed_from_pretension(bf, ref["pretension"])
    else:
        ref = file_reference(bf)
        L0 = ref["L0"]
    print(f"reference: {ref['via']}")
    worst = {}
    if ref["linear"] is not None:
        worst["linear"] = compare("linear (unloaded, cables at E, no geometric stiffness)", ref["linear"],
                                  opensees_linear(bf), args.tolerance)
    dl = opensees_dead_load(bf, L0)
    t_ref = np.array([ref["tension"][e] for e in bf.cables])
    t_ops = np.array([dl.tension[e] for e in bf.cables])
    print(f"\ndead-load state: OpenSees in {dl.loops} static solves; cable tensions "
          f"{t_ops.min() / 1e6:.3f}..{t_ops.max() / 1e6:.3f} MN, largest difference from trainbridge's "
          f"{100 * np.max(np.abs(t_ops - t_ref) / t_ref):.4f} %")
    worst["dead load"] = compare("about the dead load (geometric stiffness, Ernst modulus)", ref["dead_load"],
                                 dl.frequencies_hz, args.tolerance)
    bad = [k for k, v in worst.items() if v > args.tolerance]
    print(f"\nFAIL ({', '.join(bad)})" if bad else f"\nOK: every frequency within {100 * args.tolerance:g} %")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
