"""The vehicle slave base: one car, or a consist of identical cars, stepped by one affine map.

Copied into every FMU (as ``_tb_vehiclebase_<hash>``). A vehicle slave script only names its
model (:attr:`TrainbridgeVehicle.MODEL`): the car is built from the FMU parameters through the
vendored ``models.presets.vehicle_specs`` (``interface.spec_fields`` maps the parameters to a
``VehicleSpec``, the same description the builder derived them from), and stepped with the
map probed from ``models.vehicles.stepper.VehicleStepper``.
"""
from __future__ import annotations


import numpy as np
from tb_slavebase import TrainbridgeSlave
from tb_store import remember


class TrainbridgeVehicle(TrainbridgeSlave):
    """Vehicles whose wheels follow the rail: one car, or a consist of ``n_cars`` identical cars.

    Subclasses set :attr:`MODEL` (a key of ``interface.VEHICLE_KINDS``); :meth:`make_vehicle`
    builds one car from the parameters. The consist size is a build option (``n_cars`` in
    the manifest); the cars are coupled as :func:`models.vehicles.trains.train_from_vehicles` couples them.

    Stepping: a Newmark (or any linear one-step) step of a car is affine in its state at ``t``
    and its wheel motion at ``t + h``. The map is probed once per step size from
    ``models.vehicles.stepper.VehicleStepper`` (unit states and inputs, static loads apart) and every
    ``doStep`` is one matrix product for all cars::

        [F | q, qd, qdd](t + h) = [q, qd, qdd (t) | z, zd (t + h) | 1] @ T

    ``F`` is the force of the car on its wheelsets: eq. (9) without the wheelsets' inertia
    ``m_w z''``, which the bridge FMU carries (interface version 2).

    one row per car. :attr:`work` holds these rows (the state part is the rollback state, the
    input part is scratch) with at least two rows (a spare one for a single car), so that the
    product takes the same BLAS path whatever the number of cars: a consist of ``n`` cars gives
    bitwise the forces of ``n`` single-car FMUs stepped with the same inputs.

    The product is ``models.vehicles.stepper.affine_step`` (compiled where numba is, else its
    numpy reference). With the FMU's front library, steps of the registered size are taken by
    the same compiled step called from C (:meth:`serve`), without entering Python; any other
    step (another size, non-finite inputs) comes to :meth:`step`.
    """

    MODEL = ""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._bound = False
        self._n = self._nu = self._na = 0
        self._maps: dict[float, np.ndarray] = {}
        self._jacobian_h = None
        self._affine = None
        self._served_h = None  # the step size whose steps the front library takes (None: every step here)
        self._served = None  # what its context points to, kept alive

    @property
    def n_cars(self) -> int:
        return int(self.manifest.get("n_cars", 1))

    @property
    def summary(self) -> str:  # type: ignore[override]
        kind = self.interface.VEHICLE_KINDS[self.MODEL]
        n = self.n_cars
        what = f"{self.MODEL} ({kind.n_axles} axle{'s' if kind.n_axles > 1 else ''})"
        if n > 1:
            what = f"consist of {n} identical cars {what}, {n * kind.n_axles} axles"
        return (f"trainbridge vehicle FMU: {what}; inputs z, zd at the end of the step, outputs x, v and F, the "
                "force on each wheelset (Newmark; interface version 2: the bridge carries the wheelsets' mass)")

    def define_variables(self):
        return self.interface.vehicle_variables(self.MODEL, self.manifest.get("defaults"), self.n_cars,
                                                self.manifest.get("jacobians", True))

    def make_vehicle(self, models, p: dict):
        """One car from the parameter values ``p``, through ``models.presets.vehicle_specs``."""
        S = models.presets.vehicle_specs
        return S.vehicle_from_spec(S.VehicleSpec(**self.interface.spec_fields(self.MODEL, p)))

    # --- the affine step map -----------------------------------------------------------------
    def step_map(self, h: float) -> np.ndarray:
        """``T (3 nu + 2 na + 1, na + 3 nu)`` of one car for step ``h`` s (a few step sizes are kept)."""
        T = self._maps.get(h)
        if T is None:
            T = self._probe(h)
            remember(self._maps, h, T)
        return T

    def _probe(self, h: float) -> np.ndarray:
        return self.models().vehicles.stepper.affine_map(self._blocks, h, "newmark")

    # --- set-up ----------------------------------------------------------------------------
    def initialize(self) -> None:
        models = self.models()
        p = self.parameters()
        car = self.make_vehicle(models, p)
        na = self.interface.VEHICLE_KINDS[self.MODEL].n_axles
        if car.n_axles != na:
            raise ValueError(f"model {self.MODEL!r} built {car.n_axles} axles, the FMU has {na} per car")
        n = self.n_cars
        N = n * na
        if [self.vr[f"{b}[1]"] for b in ("x", "v", "F", "z", "zd")] != [k * N for k in range(5)]:
            raise RuntimeError("variable layout differs from x, v, F, z, zd blocks")
        for key in ("x0", "speed", "dt"):
            self.finite(key, np.array(p[key]))
        if p["dt"] <= 0:
            raise ValueError(f"dt = {p['dt']!r}: expected a positive step in s")
        consist = models.vehicles.trains.train_from_vehicles([car] * n)  # axle offsets behind the leading axle
        self._offsets = np.array(consist.axle_offsets, dtype=float)
        self._blocks = models.vehicles.stepper.VehicleBlocks.of(car)
        # the compiled step where numba is there, else its numpy reference (models.vehicles.stepper)
        self._affine = models.jit.Bound(models.vehicles.stepper.affine_step)
        self._nu, self._na, self._n = car.n_upper, na, n
        self._x0, self._speed = p["x0"], p["speed"]
        self._maps = {}
        self.step_map(p["dt"])
        # state at rest in static equilibrium; wheelset forces of the start inputs (eq. 9 less m_w z'')
        st = models.vehicles.stepper.VehicleStepper(self._blocks, p["dt"], "newmark")
        q0 = st.initial_state()
        z, zd = (w.reshape(n, na) for w in self.inputs("z", "zd"))
        F = np.concatenate([st.contact_force(q0, z[c], zd[c], np.zeros(na)) for c in range(n)])
        self._jacobian_at(p["dt"])
        self.work = np.zeros((_rows(n), 3 * self._nu + 2 * na + 1))
        self.work[:, -1] = 1.0
        self.bind_work()
        self.buf[N : 2 * N] = self._speed
        self.buf[2 * N : 3 * N] = F
        np.subtract(self._x0 + self._speed * self.state["t"], self._offsets, out=self._x_out)
        self.serve(p["dt"])

    def bind_work(self) -> None:
        """Views of :attr:`work` and :attr:`buf` used by :meth:`step`."""
        n, nu, na = self._n, self._nu, self._na
        self._bound = n > 0 and self.work.shape == (_rows(n), 3 * nu + 2 * na + 1)
        # the whole rollback state is buf and work (the state dict holds no array): saved by the
        # front library as copies of the two
        self.serve_states([self.buf, self.work] if self._bound else ())
        if not self._bound:
            if self._served_h is not None:  # its context points to the arrays replaced
                self.serve(self._served_h)
            return
        N = n * na
        w = self.work
        self._w_in = self.buf[3 * N : 5 * N]  # z, zd blocks, train order
        self._Y = np.zeros((w.shape[0], na + 3 * nu))
        self._F_out = self.buf[2 * N : 3 * N]
        self._x_out = self.buf[:N]
        if self._served_h is not None:  # new arrays: a new context
            self.serve(self._served_h)

    def serve(self, h: float) -> None:
        """Let the front library take the steps of size ``h`` (s) by the compiled step
        (``models.vehicles.stepper.served_step``, the same function as :meth:`step`'s), without
        entering Python; a step it declines (another size, non-finite inputs) comes to :meth:`step`.
        Nothing is registered without a front library or numba.
        """
        stepper = self.models().vehicles.stepper
        address = stepper.served_step() if self._bound and self._fast_struct is not None else None
        if address is None:
            self.serve_steps(None, None)
            self._served_h = self._served = None
            return
        T, params = self.step_map(h), np.array([self._x0, self._speed, h], dtype=float)
        ctx = stepper.step_context(self.work, T, self._Y, self._w_in, self._F_out, self._x_out, self._nu,
                                   self._offsets, params)
        self._served = (T, params, ctx)
        self._served_h = h
        self.serve_steps(address, int(ctx.ctypes.data))

    def _jacobian_at(self, h: float) -> None:
        """The step Jacobian outputs ``dF_dz[i,j]``, ``dF_dzd[i,j]`` (block-diagonal over the cars) for step ``h``.

        Row ``3 nu + j`` of the step map is the response to a unit ``z[j]`` (then ``zd[j]``); its
        first ``na`` columns are the forces.
        """
        T, nu, na, n = self.step_map(h), self._nu, self._na, self._n
        blocks = [T[3 * nu + q * na : 3 * nu + (q + 1) * na, :na].T for q in range(2)]  # dF_i / dz_j
        first = self.vr.get(self.interface.jacobian_names(self.interface.VEHICLE_JACOBIAN[:1], na)[0])
        if first is not None:  # None: built without the step Jacobian outputs
            self.buf[first : first + 2 * (n * na) ** 2] = np.concatenate([np.kron(np.eye(n), B).ravel() for B in blocks])
        self._jacobian_h = h

    # --- stepping ----------------------------------------------------------------------------
    def step(self, t: float, h: float) -> None:
        T = self._maps.get(h)
        if T is None:
            T = self.step_map(h)
        if h != self._jacobian_h:
            self._jacobian_at(h)
        if not self._bound:
            raise ValueError("the FMU state does not fit this instance (set a state saved after initialisation)")
        if self._served_h is not None and h != self._served_h:  # the front library takes this size from now on
            self.serve(h)
        t1 = t + h
        if not self._affine(0, self.work, T, self._Y, self._w_in, self._F_out, self._x_out, self._nu,
                            self._x0 + self._speed * t1, self._offsets):
            raise ValueError(f"non-finite wheel motion inputs z, zd: {self._w_in.tolist()}")
        self.state["t"] = t1


def _rows(n_cars: int) -> int:
    """Rows of the work array: an even number, at least 2.

    The BLAS product of an odd row count treats its last row with another kernel (another
    rounding), so a consist of 3 cars would not step bitwise like 3 single-car FMUs.
    """
    return max(2, n_cars + n_cars % 2)
