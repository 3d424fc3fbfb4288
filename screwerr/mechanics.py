"""Loads and compliance of one study (MODEL.md 6): config -> elements, compliance and
loads per pose -> the elastic deflection every sample-pose adds.

``prepare_mechanics`` wires the rooms together (like :mod:`screwerr.study`, whose
``prepare`` calls it): the elements of :mod:`screwerr.model.elastic`, the compliance of
:mod:`screwerr.propagation.compliance`, the wrench and actuator efforts of
:mod:`screwerr.propagation.loads`, and :class:`~screwerr.propagation.elastic.Elastic`,
which the engine composes into every block. A config with loads but no compliance
reports the loads (and the error columns stay geometric); compliance without loads
reports the stiffness.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from screwerr.errors import ConfigError


@dataclass
class Mechanics:
    """compliance: the :class:`~screwerr.propagation.compliance.Compliance` along the
    trajectory (or None); wrench: (P, 6) tool-point wrench at the nominal payload mass
    (N, N*mm) (or None); efforts: (P, n_act) with ``effort_columns`` (loads.parquet
    names); elastic: the deflection composed into the errors (both given), or None;
    work: ``[(entry, element, (P,) share of w . C w)]`` for the contributions (of the
    tool wrench); link_deflection: the part of a serial arm's deflection its links'
    weight and inertia give, or None."""

    compliance: object = None
    wrench: np.ndarray | None = None
    efforts: np.ndarray | None = None
    effort_columns: list[str] = field(default_factory=list)
    elastic: object = None
    work: list = field(default_factory=list)
    link_deflection: np.ndarray | None = None   # (P, 6) of a serial arm's link weights
    loads_record: dict = field(default_factory=dict)


def effort_columns(names: list[str], types: list[str]) -> list[str]:
    """``tau_<joint>_Nmm`` (revolute) or ``f_<joint>_N`` (prismatic) per actuated joint."""
    return [f"tau_{n}_Nmm" if t == "R" else f"f_{n}_N" for n, t in zip(names, types)]


def _beams(comp) -> list:
    """``[(links, section properties, label)]`` of ``compliance.beams`` (each entry's
    links resolved by the config; E, G, A, Iy, Iz, J its attributes)."""
    return [(b.link_list, b, b.label) for b in comp.beams]


def prepare_mechanics(cfg, plan_parts: dict) -> Mechanics | None:
    """The loads and compliance of a validated config (None without either key).

    ``plan_parts``: ``chain`` (a serial chain or None), ``prop`` (the propagator),
    ``trajectory``, ``params`` (the sampled parameters, the payload mass last when it is
    random). Bad input (a free direction at a pose, an untimed trajectory with inertial
    loads) raises ConfigError naming the key."""
    from screwerr.model import elastic as el
    from screwerr.propagation import compliance as cp
    from screwerr.propagation import loads as ld
    from screwerr.propagation.closure import PoseError
    from screwerr.propagation.elastic import Elastic

    loads, comp = cfg.loads, cfg.compliance
    if loads is None and comp is None:
        return None
    chain, prop, traj = plan_parts["chain"], plan_parts["prop"], plan_parts["trajectory"]
    where = str(cfg.source_path)

    def bad(message: str, path: str) -> ConfigError:
        from screwerr.config.loader import line_of

        return ConfigError(message, file=where, path=path, line=line_of(cfg, path))

    out = Mechanics()
    if comp is not None:
        try:
            if chain is not None:
                elems = el.serial_elements(chain, comp.joint_stiffness, _beams(comp),
                                           joint_label=comp.joint_labels)
                out.compliance = None if not len(elems) else cp.serial_compliance(
                    chain, prop.q, elems)
            else:
                elems = el.parallel_elements(prop.mech, comp.actuator_stiffness,
                                             _beams(comp),
                                             actuator_label=comp.actuator_labels)
                out.compliance = None if not len(elems) else cp.parallel_compliance(
                    prop.mech, prop.q_nom, prop.X, prop.mech.tool, elems)
        except PoseError as exc:
            raise bad(f"{exc}; with compliance: the mechanism is not stiff against "
                      f"every wrench there", "compliance") from None
        except (KeyError, ValueError) as exc:
            msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
            raise bad(str(msg), "compliance") from None
        if out.compliance is None:
            what = "joints" if chain is not None else "actuators"
            raise bad(f"names no elastic element: expected {what}: with a stiffness or "
                      f"beams: with a material and a section (without one the mechanism "
                      f"is rigid; leave compliance: out)", "compliance")
    if loads is not None:
        t = traj.t_s
        g = np.asarray(loads.gravity, float)
        pay = loads.payload
        mass = float(pay.mass) if pay is not None else 0.0
        random = pay is not None and pay.mass_dist is not None
        try:
            w_fixed, w_per_kg = ld.payload_wrench(
                prop.nominal, t, mass, np.asarray(pay.cog, float) if pay else np.zeros(3),
                pay.inertia_matrix() if pay else None, g, loads.inertial,
                _external(loads.wrench))
        except ValueError as exc:
            raise bad(str(exc), "loads.inertial" if loads.inertial else "loads") from None
        w_nom = w_fixed + mass * w_per_kg
        out.wrench = w_nom
        links = _links(loads)
        if chain is not None:
            out.efforts = ld.serial_efforts(chain, prop.q, t, w_nom, links, g,
                                            loads.inertial)
            out.effort_columns = effort_columns(chain.joint_names, chain.joint_types)
        else:
            out.efforts = ld.parallel_efforts(prop, t_s=t, w_tool=w_nom, links=links,
                                              gravity=g, inertial=loads.inertial)
            out.effort_columns = effort_columns(prop.mech.actuators,
                                                prop.mech.actuator_types)
        corner = _corner_note(cfg.trajectory) if loads.inertial else None
        out.loads_record = {"payload_mass_kg": mass,
                            "random_payload": random,
                            "inertial": bool(loads.inertial),
                            "gravity_m_s2": [float(g) / 1000.0 for g in loads.gravity]}
        if corner:
            out.loads_record["warning"] = corner
        if out.compliance is not None:
            C = out.compliance.C
            params = plan_parts["params"]
            d_fixed = np.einsum("pij,pj->pi", C, w_fixed if random else w_nom)
            if chain is not None and links:
                # the links' own weight (and inertia) deflects a serial arm too
                bodies = ld.serial_link_wrenches(chain, prop.q, t, links, g, loads.inertial)
                out.link_deflection = cp.serial_body_deflection(chain, prop.q, elems,
                                                                bodies)
                d_fixed = d_fixed + out.link_deflection
                out.loads_record["link_weight_deflection_max_mm"] = float(
                    np.linalg.norm(out.link_deflection[:, :3], axis=1).max())
            mp = None
            region = (mass, mass)
            if random:
                mp = [p.name for p in params].index("loads.payload.mass_kg")
                region = tuple(float(v) for v in pay.mass_dist.region())
            out.elastic = Elastic(d_fixed, np.einsum("pij,pj->pi", C, w_per_kg)
                                  if random else None, mp, mass, region)
            problem = _beyond_small(out.elastic, prop.nominal[:, :3, 3])
            if problem:
                raise bad(problem, "compliance")
            out.work = element_work(out.compliance, w_nom)
    return out


# the elastic model is linear, for small deflections: a deflection beyond these is refused
# (a stiffness or a load many orders off, most often a unit slip such as N/m for N/mm)
SMALL_ROTATION_RAD = 0.05
SMALL_TRANSLATION = 0.05          # of the tool point's distance from the base origin


def _beyond_small(el, p0: np.ndarray) -> str | None:
    """Why the deflection (at the nominal and extreme payload masses) is not small, or
    None: rotations above 0.05 rad, displacements above 5 % of the tool's reach, or not
    finite."""
    ds = [el.d_nominal]
    if el.random:
        ds += [el.d_fixed + m * el.d_per_kg for m in el.mass_region]
    reach = max(float(np.linalg.norm(p0, axis=1).max()), 1.0)
    for d in ds:
        rot = np.linalg.norm(d[:, 3:], axis=1)
        pos = np.linalg.norm(d[:, :3], axis=1)
        bad = ~(np.isfinite(rot) & np.isfinite(pos)) | (rot > SMALL_ROTATION_RAD) | \
            (pos > SMALL_TRANSLATION * reach)
        if bad.any():
            k = int(np.argmax(bad))
            return (f"the elastic deflection at pose {k} is {pos[k]:.4g} mm and "
                    f"{rot[k]:.4g} rad under its load: beyond the small deflections the "
                    f"linear elastic model is for (at most {SMALL_ROTATION_RAD} rad and "
                    f"{100 * SMALL_TRANSLATION:g} % of the tool's reach, {reach:.4g} mm); "
                    f"check the stiffness and load values and their units (N*m/rad is "
                    f"1000 N*mm/rad, N/m is 0.001 N/mm)")
    return None


def _corner_note(traj) -> str | None:
    """A warning where inertial loads meet a trajectory whose velocity jumps: waypoints
    interpolated at constant rates (``profile: linear``) with a corner between them."""
    pts = getattr(traj, "points", None)
    if getattr(traj, "profile", "rest-to-rest") != "linear" or not getattr(traj, "steps",
                                                                           None):
        return None
    if pts is None or len(pts) < 3:
        return None
    return ("the trajectory moves at constant rates between its waypoints "
            "(trajectory.profile: linear), so its velocity jumps at each inner waypoint "
            "and the d'Alembert loads there are those of a corner taken in one time step; "
            "set trajectory.profile: rest-to-rest for smooth accelerations")


def element_work(comp, w: np.ndarray) -> list:
    """Per element ``(entry, name, (P,) (D_e w) . c_e (D_e w))``: its share of the
    compliance work ``w . C w`` (N*mm), twice its strain energy; the shares sum to it."""
    W = comp.work(w)
    return [(src, name, W[:, k]) for k, (name, src) in enumerate(zip(comp.names,
                                                                    comp.sources))]


def _external(wrench):
    if wrench is None:
        return None
    return {"force": np.asarray(wrench.force, float),
            "torque": np.asarray(wrench.torque, float), "frame": wrench.frame}


def _links(loads) -> dict | None:
    links = getattr(loads, "links", None)
    if not links:
        return None
    masses = loads.link_masses
    out = {}
    for k, v in masses.items():
        cog = v.cog_point if v.cog_point is not None else v.cog_fraction
        out[k] = {"mass": float(v.mass), "cog": cog, "inertia": v.inertia_matrix()}
    return out
