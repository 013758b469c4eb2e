"""The active-set policy of unilateral contact, once for every path that steps it.

The coupled numpy step (:func:`~trainbridge.models.contact.laws.active_set_solve`), the coupled
compiled step (:func:`~trainbridge.models.contact.compiled.active_set_step`) and the bridge's side
of a partitioned step (:func:`~trainbridge.models.contact.partitioned.settle`) solve different
linear systems (their unknowns differ) but decide with these functions which wheels are in the
air, and scale a landing wheel's row with the same factor. Each is a plain function of scalars
that numpy code calls on arrays (elementwise) and the compiled steps get compiled
(:func:`~trainbridge.models.jit.rule`).

The policy (:mod:`~trainbridge.models.contact.laws` explains why):

* a wheel on the rail whose contact force comes out tensile leaves it;
* a wheel in the air that comes out below the rail *and* coming down onto it lands;
* each wheel switches at most once a step;
* a landing is a plastic impact whose impulse ``m_w (zd_rail - v)`` is spread over the step;
  ``v`` is the wheel's free flight under the vehicle's force of the same solution, so the
  landing row carries that force scaled by ``1 + cv / (h ca)``;
* after :data:`~trainbridge.models.contact.laws.MAX_ACTIVE_SET_PASSES` solves the last one is
  kept and the step is reported as unsettled.
"""
from __future__ import annotations

from ..jit import rule


@rule
def asks_to_switch(air, switched, force, z, zd, z_rail, zd_rail):
    """Whether a wheel asks to change between rail and air after a solve of the step.

    Parameters
    ----------
    air : bool or int
        The wheel is in the air in this solve.
    switched : bool or int
        It has switched already in this step (then it stays: at a jump of the rail's curvature
        both of its states can look wrong within one step; the next step settles it).
    force : float
        Its contact force, N (compression positive; 0 in the air).
    z, zd : float
        Its own displacement (m) and velocity (m/s), upward.
    z_rail, zd_rail : float
        The rail's under it, m and m/s.

    Returns
    -------
    bool
        On the rail: the force is tensile. In the air: below the rail and coming down onto it.
    """
    lands = (z < z_rail) & (zd < zd_rail)
    leaves = force < 0.0
    return (switched == 0) & (((air != 0) & lands) | ((air == 0) & leaves))


@rule
def landing_factor(m_w, h, ca, cv):
    """The factor on the vehicle's force in the contact row of a wheel landing in the step.

    The impulse ``(m_w / h)(zd_rail - v)`` with the free-flight velocity ``v = cv z_free + hv``,
    ``z_free = (-F_car / m_w - ha) / ca``, brings ``cv / (h ca)`` times ``F_car`` into the row.

    Parameters
    ----------
    m_w : float
        Wheel mass, kg: a massless wheel carries no impulse (factor 1).
    h : float
        Step, s.
    ca, cv : float
        The integrator's ``zdd = ca z + ha``, ``zd = cv z + hv`` (1/s^2, 1/s).
    """
    return 1.0 + (m_w > 0.0) * (cv / (h * ca))


@rule
def landing_impulse_rate(m_w, h):
    """``m_w / h`` (kg/s): a landing wheel's extra contact force per m/s of its velocity change,
    the average-acceleration rule spreading the end-of-step force over the step."""
    return m_w / h


@rule
def landing_impulse(force, m_w, zd_rail, zdd_rail, hv, ha, h, ca, cv):
    """The impulse of a landing, ``m_w (zd_rail - v)`` (N s), from the landing step's solution.

    The landing row is ``F = g F_car + m_w zdd + (m_w / h)(zd_rail - hv + cv ha / ca)`` with ``g``
    the :func:`landing_factor` and ``F_car`` the vehicle's force; ``v = cv z_free + hv`` with
    ``z_free = (-F_car / m_w - ha) / ca`` the velocity the wheel would have flown on. So
    ``F_car = (F - m_w zdd - (m_w / h)(zd_rail - hv + cv ha / ca)) / g`` and the impulse is
    ``m_w (zd_rail - hv + cv ha / ca) + cv F_car / ca``: the impact alone, without the step's
    ordinary contact force (which ``F h`` includes). A massless wheel has none.

    Parameters
    ----------
    force : float
        The landing step's contact force, N.
    m_w : float
        Wheel mass, kg.
    zd_rail, zdd_rail : float
        The rail's velocity (m/s) and acceleration (m/s^2) under the wheel at the end of the step.
    hv, ha : float
        The wheel's Newmark histories at the start of the step (m/s, m/s^2).
    h, ca, cv : float
        Step (s) and the integrator's coefficients (1/s^2, 1/s).
    """
    rel = zd_rail - hv + cv * ha / ca
    g = landing_factor(m_w, h, ca, cv)
    car = (force - m_w * zdd_rail - landing_impulse_rate(m_w, h) * rel) / g
    return (m_w > 0.0) * (m_w * rel + cv * car / ca)
