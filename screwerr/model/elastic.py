"""Elastic elements of a mechanism (MODEL.md 6): joint/actuator springs and beams.

- **Joint / actuator** (:class:`JointElement`): a virtual screw along the joint's own axis
  at its ``post`` slot (unit ``wz`` for R, ``vz`` for P), compliance ``1 / k``
  (rad/(N*mm) or mm/N).
- **Beam** (:class:`BeamElement`): a cantilever from its proximal end, loaded at its
  distal end (seed 002 eq. 16, Euler-Bernoulli, no shear).  Local frame at the distal
  point: x along the beam (proximal -> distal); z the distal slot frame's z made normal
  to x (the distal joint's axis where the link ends at a joint); where that z lies
  along x, the distal slot frame's x (normal to x then); y = z cross x.  ``Iz`` is the
  second moment for bending in the local x-y plane (uy, theta_z), ``Iy`` for the x-z
  plane (uz, theta_y).  Generalised coordinates, local axes at the distal point:
  deformation ``(ux, uy, uz, theta_x, theta_y, theta_z)`` (mm, rad), force
  ``(Fx, Fy, Fz, Mx, My, Mz)`` (N, N*mm) — the tool-point order.
- **Links** (:class:`~screwerr.model.mechanisms.limbs.LinkSite`): serial, one per joint,
  named by the joint: from the joint's ``post`` slot to the next joint's ``pre`` slot
  (the last to the tool); parallel: ``mech.links`` from the front-ends.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from screwerr.model.mechanisms.limbs import LinkSite, ParallelMechanism
from screwerr.model.mechanisms.serial import SCREW, SerialChain, Slot

BEAM_KEYS = ("E", "G", "A", "Iy", "Iz", "J")


def beam_compliance(L, E, G, A, Iy, Iz, J) -> np.ndarray:
    """Cantilever end compliance (seed 002 eq. 16), L (...,) mm -> (..., 6, 6).

    Rows ``(ux, uy, uz, theta_x, theta_y, theta_z)`` (mm, rad), columns ``(Fx, Fy, Fz,
    Mx, My, Mz)`` (N, N*mm), local axes at the distal end (x along the beam).  E, G in
    N/mm^2, A mm^2, Iy, Iz, J mm^4.  Signs: Fy -> +theta_z, Fz -> -theta_y.
    """
    L = np.asarray(L, float)
    C = np.zeros(L.shape + (6, 6))
    C[..., 0, 0] = L / (E * A)
    C[..., 3, 3] = L / (G * J)
    # x-y plane (Iz): uy, theta_z from Fy, Mz
    C[..., 1, 1] = L ** 3 / (3 * E * Iz)
    C[..., 1, 5] = C[..., 5, 1] = L ** 2 / (2 * E * Iz)
    C[..., 5, 5] = L / (E * Iz)
    # x-z plane (Iy): uz, theta_y from Fz, My
    C[..., 2, 2] = L ** 3 / (3 * E * Iy)
    C[..., 2, 4] = C[..., 4, 2] = -L ** 2 / (2 * E * Iy)
    C[..., 4, 4] = L / (E * Iy)
    return C


def beam_frames(p0: np.ndarray, T1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Local beam frames from the proximal points p0 (P, 3) and the distal slot frames
    T1 (P, 4, 4) (base frame, mm) -> rotations R (P, 3, 3) (columns x, y, z) and
    lengths L (P,) (see the module docstring for the y/z rule)."""
    p1 = T1[:, :3, 3]
    d = p1 - p0
    L = np.linalg.norm(d, axis=1)
    zf, xf = T1[:, :3, 2], T1[:, :3, 0]
    # zero length: the distal frame's x (the compliance is zero there anyway)
    x = np.where(L[:, None] > 0, d / np.where(L > 0, L, 1.0)[:, None], xf)
    zn = zf - x * np.sum(zf * x, axis=1, keepdims=True)
    nz = np.linalg.norm(zn, axis=1)
    alt = xf - x * np.sum(xf * x, axis=1, keepdims=True)
    use = nz > 1e-6                    # relative: |z_f| = 1
    z = np.where(use[:, None], zn, alt)
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=2), L


@dataclass
class JointElement:
    """A joint or actuator spring: ``targets`` [(limb, Slot)] where the unit screw ``xi``
    (6,) (w, v) acts, stiffness ``k`` (N*mm/rad for R, N/mm for P; ``inf``: rigid)."""

    name: str
    source: str
    targets: list[tuple[int, Slot]]
    xi: np.ndarray
    k: float
    kind: str = "R"

    @property
    def dim(self) -> int:
        return 1


@dataclass
class BeamElement:
    """A beam on the link ``sites`` (one per limb carrying it; the first gives the
    geometry): E, G (N/mm^2), A (mm^2), Iy, Iz, J (mm^4)."""

    name: str
    source: str
    sites: list[LinkSite]
    E: float
    G: float
    A: float
    Iy: float
    Iz: float
    J: float

    @property
    def dim(self) -> int:
        return 6

    def compliance(self, L) -> np.ndarray:
        """(..., 6, 6) at lengths L (...,) mm (:func:`beam_compliance`)."""
        return beam_compliance(L, self.E, self.G, self.A, self.Iy, self.Iz, self.J)


@dataclass
class Elements:
    """The elastic elements of one mechanism, in order (joints/actuators, then beams)."""

    items: list = field(default_factory=list)

    def __iter__(self):
        return iter(self.items)

    def __len__(self) -> int:
        return len(self.items)

    @property
    def names(self) -> list[str]:
        return [e.name for e in self.items]


# -- link catalogues -----------------------------------------------------------------------
def serial_links(chain: SerialChain) -> dict[str, LinkSite]:
    """One link per joint, named by the joint: post slot -> next joint's pre slot (the
    last: -> the tool, the end of the chain); limb 0."""
    n = chain.n_joints
    tool = Slot(n, len(chain.pieces[n]))
    out = {}
    for k, name in enumerate(chain.joint_names):
        distal = chain.slots[k + 1]["pre"] if k + 1 < n else tool
        out[name] = LinkSite(0, chain.slots[k]["post"], distal)
    return out


def _links(obj) -> dict[str, list[LinkSite]]:
    if isinstance(obj, SerialChain):
        return {k: [v] for k, v in serial_links(obj).items()}
    return dict(obj.links)


def catalogue(obj) -> dict[str, list[str]]:
    """Names a compliance config may use: serial ``{"joints": [...], "links": [...]}``,
    parallel ``{"actuators": [...], "links": [...]}``."""
    if isinstance(obj, SerialChain):
        return {"joints": list(obj.joint_names), "links": list(obj.joint_names)}
    return {"actuators": list(obj.actuators), "links": list(obj.links)}


def _props(props) -> dict[str, float]:
    get = props.get if isinstance(props, Mapping) else (lambda k: getattr(props, k, None))
    out = {}
    for k in BEAM_KEYS:
        v = get(k)
        if v is None:
            raise ValueError(f"beam properties need {', '.join(BEAM_KEYS)}: {k} missing")
        v = float(v)
        if not v > 0 or not np.isfinite(v):
            raise ValueError(f"beam property {k} must be positive and finite, got {v}")
        out[k] = v
    return out


def _stiffness(name: str, k, what: str) -> float:
    k = float(k)
    if not k > 0:
        raise ValueError(f"{what} {name}: stiffness must be positive, got {k}")
    return k


def _expand(table: Mapping, names: list[str], what: str) -> dict[str, float]:
    """``{"all": k, name: k}`` -> per name (names override ``all``)."""
    unknown = [n for n in table if n != "all" and n not in names]
    if unknown:
        raise KeyError(f"unknown {what} {unknown[0]!r}: the mechanism has "
                       f"{', '.join(names) or 'none'}")
    out = {}
    if "all" in table:
        out = {n: _stiffness(n, table["all"], what) for n in names}
    for n, k in table.items():
        if n != "all":
            out[n] = _stiffness(n, k, what)
    return out


def _beams(links: dict[str, list[LinkSite]], beams) -> list[BeamElement]:
    out, seen = [], {}
    for j, entry in enumerate(beams or []):
        sel, props = entry[0], entry[1]
        label = entry[2] if len(entry) > 2 else f"compliance.beams[{j}]"
        pr = _props(props)
        names = list(links) if sel == "all" else ([sel] if isinstance(sel, str) else list(sel))
        for nm in names:
            if nm not in links:
                raise KeyError(f"unknown link {nm!r} in {label}: the mechanism has "
                               f"{', '.join(links) or 'no links'}")
            if nm in seen:
                raise ValueError(f"link {nm} has a beam in {seen[nm]} and in {label}")
            seen[nm] = label
            out.append(BeamElement(nm, label, list(links[nm]), **pr))
    return out


def _label(label: str | Mapping, name: str) -> str:
    """The config entry an element came from: one label, or a label per name."""
    return label if isinstance(label, str) else label.get(name, "compliance")


def serial_elements(chain: SerialChain, joints: Mapping | None = None, beams=None, *,
                    joint_label: str | Mapping = "compliance.joints") -> Elements:
    """Elements of a serial chain.

    joints: ``{joint name | "all": k}``; beams: ``[(link names | "all", props, label)]``
    with props a mapping or object with E, G, A, Iy, Iz, J; joint_label: the config entry
    of the springs, one label or ``{joint name: label}``.  Unknown names: KeyError.
    """
    ks = _expand(joints or {}, list(chain.joint_names), "joint")
    items = []
    for k, name in enumerate(chain.joint_names):
        if name in ks and np.isfinite(ks[name]):
            jt = chain.joint_types[k]
            items.append(JointElement(name, _label(joint_label, name),
                                      [(0, chain.slots[k]["post"])],
                                      SCREW["wz" if jt == "R" else "vz"], ks[name], jt))
    return Elements(items + _beams(_links(chain), beams))


def parallel_elements(mech: ParallelMechanism, actuators: Mapping | None = None, beams=None,
                      *, actuator_label: str | Mapping = "compliance.actuators"
                      ) -> Elements:
    """Elements of a parallel mechanism: actuators ``{name | "all": k}`` (every limb the
    actuator drives), beams as :func:`serial_elements` on ``mech.links``."""
    ks = _expand(actuators or {}, list(mech.actuators), "actuator")
    items = []
    for a, jt in zip(mech.actuators, mech.actuator_types):
        if a in ks and np.isfinite(ks[a]):
            tg = mech.actuation[a]
            items.append(JointElement(a, _label(actuator_label, a),
                                      [(t.limb, t.slot) for t in tg],
                                      np.asarray(tg[0].xi, float), ks[a], jt))
    return Elements(items + _beams(_links(mech), beams))
