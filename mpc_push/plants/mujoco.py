"""MuJoCo truth plant: palm 1 | object | palm 2 in a physics engine reviewers know.

The model is generated from :class:`~mpc_push.core.model.Params` as MJCF (see
:func:`mjcf`): left to right, palm 1 (a box), the object (a sphere), palm 2
(a box).  A sphere touches a flat palm in exactly one point, so each palm has
one contact (a box-box pair would have four, splitting the same force four
ways at twice the cost).

* Palm ``i`` is a box on a slide joint along ``x`` with joint damping ``b_i``
  and stiffness ``c_i`` about ``springref = 0`` (the touching position), and
  a motor (gear 1, unlimited ``ctrlrange``) that applies ``tau_i``:
  ``m_i x_i'' + b_i x_i' + c_i x_i = tau_i - F_i`` (eq. 2-3).
* The object (mass ``m_o``) is on a slide joint along ``x`` (variant
  ``slide``), or on slides along ``x`` and ``z`` (variant ``held``: gravity
  along ``-z``, held up only by palm friction ``mu``; it cannot rotate: the
  paper's model is one-dimensional).
* Contacts exist ONLY between a palm and the object (``contype`` /
  ``conaffinity`` bit masks: palms ``1/2``, object ``2/1``; no floor), stiff:
  ``solref = (2 h, 1)`` (the smallest time constant MuJoCo accepts at step
  ``h``, critically damped) and a constant impedance
  ``solimp = (0.99, 0.99, ...)``.  ``slide`` uses frictionless contacts
  (``condim 1``: nothing slides tangentially); ``held`` uses ``condim 3`` with
  elliptic friction cones and ``impratio = 100`` (friction 100 times harder
  than the normal direction), so static friction holds with a creep of
  7e-8 m/s instead of 7e-6 m/s.

Coordinates are the paper's: each body sits at its touching position when its
joint is at 0 (palm 1 at ``-(L_o + w_p)``, palm 2 at ``+(L_o + w_p)``, with
``L_o`` the object's half-length and ``w_p`` the palm half-width), so the
joint positions are ``x1, x_o, x2`` with contact at ``x1 = x_o = x2``, and
``gap1 = x_o - x1``, ``gap2 = x2 - x_o`` are the distances between the
surfaces (negative while the soft contact is penetrated, about 1e-9 m here).

Readings, after ``mj_forward`` with the actuators at ``tau``: contact forces
from MuJoCo's contact data (``mj_contactForce``, the normal component summed
over the palm's contact points; sign per palm, ``F1 >= 0``, ``F2 <= 0``,
exactly 0.0 without a contact); ``a_o`` from ``qacc``.  A palm is in contact
while MuJoCo lists a contact between it and the object (surface distance
``<= 0``).

Integration: :meth:`MujocoPlant.advance` takes ``duration / h`` MuJoCo steps;
before each step the motor controls are set to the ramp ``tau0 + u t`` at the
step's midpoint ``t = (j + 1/2) h`` (so each step receives the exact impulse
of the ramp).  Integrator ``RK4`` at ``h = 1e-4`` s: on ``paper_nominal`` it
stays within 4e-9 m and 3e-8 m/s of the exact rigid plant, three orders of
magnitude below the controller's own tracking error (6e-6 m, 2e-5 m/s);
semi-implicit Euler / ``implicitfast`` at the same step are off by 7e-5 m,
more than the tracking error (measurements in ``docs/mujoco.md``).

Drops (variant ``held``): the object is dropped when it is more than
``drop_distance`` (5 cm) below its start, or when no palm has touched it for
longer than ``drop_no_contact`` (50 ms); :attr:`StepReport.dropped` is then
set and :attr:`MujocoPlant.drop_time` records when.

External force: ``f_ext`` [N] along ``+x`` on the object, applied as
``xfrc_applied`` (held constant over an :meth:`~MujocoPlant.advance` call).

Needs the optional extra ``mpc-push[mujoco]`` (``mujoco >= 3.1``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mpc_push.core.model import Params
from mpc_push.core.numbers import whole_steps
from mpc_push.errors import ParameterError, SimulationError, install_hint
from mpc_push.plants.base import GAP_TOLERANCE, Observation, Plant, StepReport, finite_pair

try:
    import mujoco
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError(f"the MuJoCo plant needs the 'mujoco' extra: {install_hint('mujoco')}") from exc


VARIANTS = ("slide", "held")
INTEGRATORS = ("Euler", "implicitfast", "implicit", "RK4")


class _Warnings:
    """MuJoCo's warning handler while this module is loaded: keep the text, print nothing.

    MuJoCo's own handler prints each warning ("Nan, Inf or huge value in QACC ...") to stdout
    and appends it to ``MUJOCO_LOG.TXT`` in the working directory.  The plant reads the
    warnings from ``MjData.warning`` after every call and ends the run with a
    :class:`~mpc_push.errors.SimulationError` naming them, so their text is kept here (the
    last one, for that message) instead.  The handler is process-wide (MuJoCo has one); it is
    installed when the module is imported.
    """

    last = ""

    @classmethod
    def handle(cls, text: str) -> None:
        cls.last = " ".join(str(text).split())[:200]


mujoco.set_mju_user_warning(_Warnings.handle)


@dataclass(frozen=True)
class Geometry:
    """Sizes [m].  Only ``palm_half_width`` and ``object_half_length`` (along
    the line) enter the dynamics, through the offsets of the bodies."""

    palm_half_width: float = 0.01  # palm box, along x
    palm_half_depth: float = 0.05  # along y
    palm_half_height: float = 0.20  # along z: the object stays between the palms for a 5 cm slip
    object_half_length: float = 0.05  # the object sphere's radius


@dataclass(frozen=True)
class ContactSettings:
    """Palm-object contact parameters (MuJoCo ``solref`` / ``solimp`` / solver).

    ``timeconst = None`` means ``2 h``, the stiffest MuJoCo allows at step ``h``.
    """

    timeconst: float | None = None  # s
    dampratio: float = 1.0
    impedance: float = 0.99  # solimp dmin = dmax (constant impedance)
    width: float = 0.001  # solimp width [m] (irrelevant when dmin = dmax)
    impratio: float = 100.0  # held only: friction 100x harder than the normal: no creep
    solver_tolerance: float = 1e-10
    solver_iterations: int = 100


def mjcf(
    params: Params,
    timestep: float,
    *,
    variant: str = "slide",
    mu: float = 1.0,
    gravity: float = 9.81,
    integrator: str = "RK4",
    geometry: Geometry = Geometry(),
    contact: ContactSettings = ContactSettings(),
) -> str:
    """The MJCF text of the three-body model (see the module docstring)."""
    p, g, c = params, geometry, contact
    tc = 2.0 * timestep if c.timeconst is None else c.timeconst
    held = variant == "held"
    off = g.object_half_length + g.palm_half_width
    condim = 3 if held else 1
    solref = f"{tc!r} {c.dampratio!r}"
    solimp = f"{c.impedance!r} {c.impedance!r} {c.width!r} 0.5 2"
    grav = f"0 0 {-gravity!r}" if held else "0 0 0"

    def geom(name: str, kind: str, size: tuple[float, ...], contype: int, conaffinity: int) -> str:
        return (
            f'<geom name="{name}" type="{kind}" size="{" ".join(repr(v) for v in size)}" '
            f'contype="{contype}" conaffinity="{conaffinity}" condim="{condim}" '
            f'friction="{mu!r} 0 0" solref="{solref}" solimp="{solimp}" margin="0" gap="0"/>'
        )

    def inertial(mass: float) -> str:
        return f'<inertial pos="0 0 0" mass="{mass!r}" diaginertia="1e-3 1e-3 1e-3"/>'

    palm_size = (g.palm_half_width, g.palm_half_depth, g.palm_half_height)
    obj_size = (g.object_half_length,)
    obj_joints = '<joint name="object_x" type="slide" axis="1 0 0" damping="0" stiffness="0"/>'
    if held:
        obj_joints += '\n      <joint name="object_z" type="slide" axis="0 0 1"/>'
    return f"""<mujoco model="mpc_push_{variant}">
  <compiler angle="radian"/>
  <option timestep="{timestep!r}" integrator="{integrator}" gravity="{grav}"
          cone="elliptic" solver="Newton" iterations="{c.solver_iterations}"
          tolerance="{c.solver_tolerance!r}" impratio="{c.impratio!r}"/>
  <worldbody>
    <body name="palm1" pos="{-off!r} 0 0">
      <joint name="palm1_x" type="slide" axis="1 0 0" damping="{p.b1!r}"
             stiffness="{p.c1!r}" springref="0"/>
      {inertial(p.m1)}
      {geom("palm1", "box", palm_size, 1, 2)}
    </body>
    <body name="object" pos="0 0 0">
      {obj_joints}
      {inertial(p.mo)}
      {geom("object", "sphere", obj_size, 2, 1)}
    </body>
    <body name="palm2" pos="{off!r} 0 0">
      <joint name="palm2_x" type="slide" axis="1 0 0" damping="{p.b2!r}"
             stiffness="{p.c2!r}" springref="0"/>
      {inertial(p.m2)}
      {geom("palm2", "box", palm_size, 1, 2)}
    </body>
  </worldbody>
  <actuator>
    <motor name="tau1" joint="palm1_x" gear="1" ctrllimited="false"/>
    <motor name="tau2" joint="palm2_x" gear="1" ctrllimited="false"/>
  </actuator>
</mujoco>
"""


class MujocoPlant(Plant):
    """Palm 1 | object | palm 2 simulated by MuJoCo (soft, stiff contacts).

    Parameters
    ----------
    params : Params
        True physical parameters (kg, N s/m, N/m).
    timestep : float
        MuJoCo step ``h`` [s], default 1e-4 s; a control period must be a
        whole number of steps.
    variant : {"slide", "held"}
        ``slide``: the object slides on a frictionless line, no gravity.
        ``held``: gravity along ``-z``; the object is held up only by palm
        friction (``grip`` required).
    grip : object with ``mu`` and ``gravity``, optional
        Palm friction coefficient and gravity [m/s^2] (a
        :class:`~mpc_push.config.scenario.GripConfig`); used by ``held`` only.
    integrator : str
        MuJoCo integrator, default ``RK4`` (see the module docstring).
    drop_distance : float
        ``held``: the object counts as dropped this far below its start [m].
    drop_no_contact : float
        ``held``: ... or after this long with no palm touching it [s].
    geometry, contact
        Body sizes and contact parameters (defaults documented in docs/mujoco.md).

    Attributes
    ----------
    model, data
        The ``mujoco.MjModel`` / ``mujoco.MjData``.
    drop_time : float or None
        When the object was found dropped [s] (``held``), else ``None``.
    mean_F1, mean_F2 : float
        Mean contact forces on the object over the last :meth:`advance` [N],
        from the palms' momentum balance (impulse / duration).  While a palm
        slides along the object the sampled forces chatter at kHz rates;
        these means do not alias it.
    """

    type = "mujoco"

    def __init__(
        self,
        params: Params,
        timestep: float = 1e-4,
        *,
        variant: str = "slide",
        grip: Any = None,
        integrator: str = "RK4",
        drop_distance: float = 0.05,
        drop_no_contact: float = 0.05,
        geometry: Geometry = Geometry(),
        contact: ContactSettings = ContactSettings(),
    ) -> None:
        if not isinstance(params, Params):
            raise ParameterError(f"params: expected Params, got {type(params).__name__}")
        timestep = _positive(timestep, "timestep")
        if variant not in VARIANTS:
            raise ParameterError(f"variant: expected one of {VARIANTS}, got {variant!r}")
        if integrator not in INTEGRATORS:
            raise ParameterError(f"integrator: expected one of {INTEGRATORS}, got {integrator!r}")
        mu, gravity = 1.0, 9.81
        if variant == "held":
            if grip is None:
                raise ParameterError("variant 'held' needs grip (palm friction mu and gravity)")
            mu = _positive(getattr(grip, "mu", None), "grip.mu")
            gravity = _positive(getattr(grip, "gravity", None), "grip.gravity")
        self.params = params
        self.timestep = timestep
        self.variant = variant
        self.mu = mu
        self.gravity = gravity if variant == "held" else 0.0
        self.drop_distance = _positive(drop_distance, "drop_distance")
        self.drop_no_contact = _positive(drop_no_contact, "drop_no_contact")
        self.geometry = geometry
        self.xml = mjcf(
            params,
            timestep,
            variant=variant,
            mu=mu,
            gravity=gravity,
            integrator=integrator,
            geometry=geometry,
            contact=contact,
        )
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        adr = {n: int(m.jnt_qposadr[m.joint(n).id]) for n in ("palm1_x", "object_x", "palm2_x")}
        self._q1, self._qo, self._q2 = adr["palm1_x"], adr["object_x"], adr["palm2_x"]
        self._dof_o = int(m.jnt_dofadr[m.joint("object_x").id])
        self._dof1 = int(m.jnt_dofadr[m.joint("palm1_x").id])
        self._dof2 = int(m.jnt_dofadr[m.joint("palm2_x").id])
        self._qz = int(m.jnt_qposadr[m.joint("object_z").id]) if variant == "held" else -1
        self._geom1 = m.geom("palm1").id
        self._geom2 = m.geom("palm2").id
        self._body_o = m.body("object").id
        self._t0 = 0.0
        self._k = 0
        self._ready = False
        self._no_contact = 0.0
        self.drop_time: float | None = None
        self.mean_F1 = 0.0
        self.mean_F2 = 0.0

    # ------------------------------------------------------------------ state

    @property
    def t(self) -> float:
        """Current time [s]."""
        return self._t0 + self._k * self.timestep

    @property
    def z_o(self) -> float:
        """Object height relative to its start [m] (0.0 in ``slide``)."""
        return float(self.data.qpos[self._qz]) if self._qz >= 0 else 0.0

    @property
    def vz_o(self) -> float:
        """Object vertical velocity [m/s] (0.0 in ``slide``)."""
        if self._qz < 0:
            return 0.0
        dof = int(self.model.jnt_dofadr[self.model.joint("object_z").id])
        return float(self.data.qvel[dof])

    # -------------------------------------------------------------- interface

    def reset(self, t0: float, x_o: float, v_o: float, tau0: ArrayLike) -> Observation:
        """Both palms touching the object at ``x_o`` [m], all moving at ``v_o`` [m/s]."""
        t0, x, v = (_finite(t0, "t0"), _finite(x_o, "x_o"), _finite(v_o, "v_o"))
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        _Warnings.last = ""
        d.qpos[[self._q1, self._qo, self._q2]] = x
        dofs = [int(m.jnt_dofadr[m.joint(n).id]) for n in ("palm1_x", "object_x", "palm2_x")]
        d.qvel[dofs] = v
        d.time = t0
        self._t0, self._k = t0, 0
        self._no_contact = 0.0
        self.drop_time = None
        self._ready = True
        return self.observe(tau0)

    def observe(self, tau: ArrayLike, f_ext: float = 0.0) -> Observation:
        """State, contact forces [N] and object acceleration [m/s^2] now, actuators at ``tau`` [N].

        Runs ``mj_forward`` (the state is not changed).
        """
        self._require_reset()
        tau1, tau2 = self._pair(tau, "tau")
        d = self.data
        d.ctrl[0], d.ctrl[1] = tau1, tau2
        d.xfrc_applied[self._body_o, 0] = self._force(f_ext)
        mujoco.mj_forward(self.model, d)
        F1, F2, c1, c2 = self._contact_forces()
        q, qv = d.qpos, d.qvel
        m = self.model
        x1, xo, x2 = float(q[self._q1]), float(q[self._qo]), float(q[self._q2])
        v1 = float(qv[m.jnt_dofadr[m.joint("palm1_x").id]])
        v2 = float(qv[m.jnt_dofadr[m.joint("palm2_x").id]])
        return Observation(
            t=self.t,
            x_o=xo,
            v_o=float(qv[self._dof_o]),
            a_o=float(d.qacc[self._dof_o]),
            x1=x1,
            v1=v1,
            x2=x2,
            v2=v2,
            F1=F1,
            F2=F2,
            gap1=xo - x1,
            gap2=x2 - xo,
            contact1=c1,
            contact2=c2,
            z_o=self.z_o,
        )

    def advance(self, tau0: ArrayLike, u: ArrayLike, duration: float, f_ext: float = 0.0) -> StepReport:
        """Integrate over ``duration`` [s] with ``tau(t) = tau0 + u (t - t_now)`` [N, N/s].

        The controls of step ``j`` are the ramp at the step's midpoint.  Forces
        in the report are MuJoCo's at the start of each step (normal
        components, ``efc_force`` of the elliptic cones, the same numbers
        ``mj_contactForce`` returns); gaps are those after each step.
        """
        self._require_reset()
        t1, t2 = self._pair(tau0, "tau0")
        u1, u2 = self._pair(u, "u")
        fx = self._force(f_ext)
        n = self._substeps(duration)
        m, d = self.model, self.data
        h = self.timestep
        g1id, g2id = self._geom1, self._geom2
        q1, qo, q2, qz = self._q1, self._qo, self._q2, self._qz
        held = self.variant == "held"
        d.xfrc_applied[self._body_o, 0] = fx
        # fixed buffers (contact and efc views live in MuJoCo's arena: re-read them)
        ctrl, qpos, qfrc = d.ctrl, d.qpos, d.qfrc_constraint
        dof1, dof2 = self._dof1, self._dof2

        min_f1 = math.inf
        min_nf2 = math.inf
        max_gap = 0.0
        n_sep = 0
        impacts = 0
        prev1, prev2 = self._touching()
        qv = d.qvel
        x1a, x2a = float(qpos[q1]), float(qpos[q2])
        v1a, v2a = float(qv[dof1]), float(qv[dof2])
        step = mujoco.mj_step
        for j in range(n):
            s = (j + 0.5) * h
            ctrl[0] = t1 + u1 * s
            ctrl[1] = t2 + u2 * s
            step(m, d)
            # Forces of the forward pass at the start of this step.  The palms
            # have no constraint other than their contacts with the object and
            # their only dof is along the normal, so the generalized constraint
            # force on palm i's joint is -F_i exactly (J^T efc_force; the test
            # suite checks it against mj_contactForce).
            nc = d.ncon  # a sphere touches a flat palm in one point: ncon <= 2
            if nc == 2:  # both touching: gaps <= 0, nothing separated
                f1 = -float(qfrc[dof1])
                nf2 = float(qfrc[dof2])
                if f1 < min_f1:
                    min_f1 = f1
                if nf2 < min_nf2:
                    min_nf2 = nf2
                impacts += (not prev1) + (not prev2)
                prev1 = prev2 = True
                if held:
                    self._no_contact = 0.0
                    if self.drop_time is None and qpos[qz] < -self.drop_distance:
                        self.drop_time = self._t0 + (self._k + j + 1) * h
                continue
            if nc == 1:
                gg = d.contact.geom[0].tolist()
                on1, on2 = g1id in gg, g2id in gg
            else:
                on1 = on2 = False
            f1 = -float(qfrc[dof1]) if on1 else 0.0
            nf2 = float(qfrc[dof2]) if on2 else 0.0
            min_f1 = min(min_f1, f1)
            min_nf2 = min(min_nf2, nf2)
            impacts += int(on1 and not prev1) + int(on2 and not prev2)
            prev1, prev2 = on1, on2
            xo = float(qpos[qo])
            g1, g2 = xo - float(qpos[q1]), float(qpos[q2]) - xo
            gm = g1 if g1 > g2 else g2
            if gm > max_gap:
                max_gap = gm
            if gm > GAP_TOLERANCE:
                n_sep += 1
            if held and self.drop_time is None:
                if on1 or on2:
                    self._no_contact = 0.0
                else:
                    self._no_contact += h
                if qpos[qz] < -self.drop_distance or self._no_contact > self.drop_no_contact:
                    self.drop_time = self._t0 + (self._k + j + 1) * h
        self._k += n
        # Mean contact forces over the call from each palm's momentum balance:
        # int F_i = int tau_i - b_i dx_i - c_i int x_i - m_i dv_i, with int x_i
        # by the cubic Hermite rule T (x_a + x_b)/2 + T^2 (v_a - v_b)/12 (error
        # O(T^5)).  They do not alias the kHz chatter of a sliding soft contact
        # as the samples do.
        T = n * h
        p = self.params
        x1b, x2b = float(qpos[q1]), float(qpos[q2])
        v1b, v2b = float(qv[dof1]), float(qv[dof2])
        mean_x1 = 0.5 * (x1a + x1b) + T * (v1a - v1b) / 12.0
        mean_x2 = 0.5 * (x2a + x2b) + T * (v2a - v2b) / 12.0
        self.mean_F1 = t1 + 0.5 * u1 * T - p.b1 * (x1b - x1a) / T - p.c1 * mean_x1 - p.m1 * (v1b - v1a) / T
        self.mean_F2 = t2 + 0.5 * u2 * T - p.b2 * (x2b - x2a) / T - p.c2 * mean_x2 - p.m2 * (v2b - v2a) / T
        state = d.qpos.sum() + d.qvel.sum()
        if not math.isfinite(state):
            raise SimulationError(
                f"mujoco plant: non-finite state qpos={d.qpos.tolist()} at t = {self.t:.9g} s"
            )
        if d.warning.number.any():
            # e.g. mjWARN_BADQACC: MuJoCo would silently reset the state
            bad = np.flatnonzero(d.warning.number)
            names = ", ".join(mujoco.mjtWarning(int(i)).name for i in bad)
            said = f" ({_Warnings.last})" if _Warnings.last else ""
            raise SimulationError(f"mujoco plant: MuJoCo warned ({names}) by t = {self.t:.9g} s{said}")
        return StepReport(
            separated_time=n_sep * h,
            max_gap=max_gap,
            impacts=impacts,
            min_F1=max(min_f1, 0.0),
            max_F2=-max(min_nf2, 0.0),
            dropped=self.drop_time is not None,  # stays dropped once dropped
        )

    # ---------------------------------------------------------------- helpers

    def _touching(self) -> tuple[bool, bool]:
        """Palm contacts listed in the data now (from the last forward pass)."""
        d = self.data
        nc = d.ncon
        if not nc:
            return False, False
        geom = d.contact.geom[:nc]
        return bool((geom == self._geom1).any()), bool((geom == self._geom2).any())

    def _contact_forces(self) -> tuple[float, float, bool, bool]:
        """``(F1, F2, contact1, contact2)`` from ``mj_contactForce`` (normal components)."""
        m, d = self.model, self.data
        f = np.zeros(6)
        F1 = F2 = 0.0
        c1 = c2 = False
        for i in range(d.ncon):
            con = d.contact[i]
            palm1 = self._geom1 in (con.geom1, con.geom2)
            palm2 = self._geom2 in (con.geom1, con.geom2)
            if not (palm1 or palm2):
                continue
            if con.efc_address >= 0:
                mujoco.mj_contactForce(m, d, i, f)
                normal = float(f[0])  # contact frame: normal first, >= 0 (pushing apart)
            else:
                normal = 0.0
            if palm1:
                c1, F1 = True, F1 + normal
            else:
                c2, F2 = True, F2 - normal
        return F1, F2, c1, c2

    def _force(self, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            raise ParameterError(f"f_ext: expected a number, got {value!r}")
        f = float(value)
        if not math.isfinite(f):
            raise SimulationError(f"mujoco plant: non-finite f_ext = {f!r} at t = {self.t:.9g} s")
        return f

    def _require_reset(self) -> None:
        if not self._ready:
            raise SimulationError("mujoco plant: call reset() before observe()/advance()")

    def _pair(self, value: ArrayLike, name: str) -> tuple[float, float]:
        return finite_pair(value, name, "mujoco", self.t)

    def _substeps(self, duration: float) -> int:
        d = _positive(duration, "duration")
        n = whole_steps(d, self.timestep)
        if n is None:
            raise ParameterError(
                f"duration: {d!r} s is not a multiple of the plant timestep {self.timestep!r} s"
            )
        return n


def _finite(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(f"{name}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{name}: must be finite, got {value!r}")
    return value


def _positive(value: Any, name: str) -> float:
    value = _finite(value, name)
    if value <= 0.0:
        raise ParameterError(f"{name}: must be > 0, got {value!r}")
    return value
