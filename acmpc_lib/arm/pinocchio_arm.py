"""A serial arm from any URDF, through pinocchio: the second implementation of the arm protocol.

:class:`PinocchioArm` implements :class:`acmpc_lib.arm.model.ArmModel` with pinocchio's
rigid-body algorithms, the way Crocoddyl's models sit over pinocchio: the constant description
(``pin.Model``) and a workspace (``pin.Data``) that the instance creates and owns. Two arms
never share a workspace, and nothing is cached at module level. pinocchio (``pin`` on the
package index, pinned in ``environment.txt``) is imported when an arm is built, so the rest of
the library works without it.

What each protocol method calls (pinocchio 4.1)
-----------------------------------------------
* ``mass_matrix``: ``crba`` (the composite-rigid-body algorithm; its upper triangle, mirrored).
* ``bias``: ``nonLinearEffects`` (``C(q, dq) dq + G(q)``, i.e. ``rnea(q, dq, 0)``);
  ``gravity``: ``computeGeneralizedGravity``.
* ``forward_kinematics``: ``forwardKinematics`` + ``updateFramePlacement`` of the contact
  frame, its translation in the world.
* ``jacobian``: ``computeJointJacobians`` + ``getFrameJacobian`` in ``LOCAL_WORLD_ALIGNED``
  (the frame origin's velocity in world axes), its linear rows.
* ``kinematic_hessian``: closed form for revolute joints from that Jacobian: with ``a_j`` the
  world axis of joint ``j`` (the angular rows) and ``J_k`` the linear column of a joint
  ``k`` at or after ``j`` in the chain, ``d^2 p / dq_j dq_k = a_j x J_k``.
* ``forward_dynamics``: ``aba`` (articulated-body algorithm) with ``u + J^T f_ext``;
  ``inverse_dynamics``: ``rnea``; energies: ``computeKineticEnergy``,
  ``computePotentialEnergy``.

The contact point and the course's conventions
----------------------------------------------
The contact point is the origin of a URDF frame (``contact_frame``, e.g. the end-effector
link, or the child of a fixed joint). Without ``plane_axes`` it is the 3-D world point
``(x, y, z)`` (``dim = 3``). A planar arm passes ``plane_axes=(h, v)``: the course's 2-D point
is ``(p[h], p[v])`` of the world point (``dim = 2``), e.g. ``(0, 2)`` for an arm that moves in
the world's x-z plane, read as the course's ``(x, y)``. The construction checks that the arm
is planar in that plane (the dropped coordinate's Jacobian row vanishes) and refuses it
otherwise. The last axis of the contact space is *up* (the table normal, :mod:`model`), so
gravity acts along minus the world axis ``v`` (planar) or ``z`` (3-D); its magnitude is
``gravity`` (default 9.81 m/s^2). Joint angles are the URDF's: zero where the URDF draws the
link, each relative to its parent, positive about the joint's ``axis``.

Supported joints: one-degree-of-freedom revolute joints along one chain (the arms of this
course, the UR5 and the Panda). Continuous joints (two coordinates per angle in pinocchio),
prismatic, floating or mimic joints, and joints that do not move the contact frame are refused
with a message saying which joint and why.
"""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from acmpc_lib.arm.model import JointLimits, check_vector
from acmpc_lib.errors import ProblemDefinitionError

#: pinocchio's one-degree-of-freedom revolute joints (``JointModel.shortname()``).
REVOLUTE_JOINTS = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")
#: The robot descriptions the course ships (kinematics, inertias, limits; no meshes).
ROBOTS_DIR = Path(__file__).resolve().parents[2] / "data" / "robots"
#: Course robot -> (URDF file in :data:`ROBOTS_DIR`, contact frame, plane axes).
COURSE_ROBOTS = MappingProxyType({
    "two-link": ("two_link.urdf", "ee", (0, 2)),
    "three-link-planar": ("three_link_planar.urdf", "ee", (0, 2)),
    "ur5": ("ur5.urdf", "ee", None),
})
#: Relative size of a Jacobian entry below which the dropped axis of ``plane_axes`` counts as
#: not moving (round-off of the rigid-body algorithms is ~1e-16 of the arm's reach).
PLANAR_TOL = 1e-9


def _pinocchio() -> Any:
    """Import pinocchio (lazily: the rest of the library works without it)."""
    try:
        import pinocchio
    except ImportError as exc:
        raise ProblemDefinitionError(
            "building an arm from a URDF needs pinocchio, which is not installed.",
            term="PinocchioArm", hint="pip install pin==4.1.0 (pinned in environment.txt)."
        ) from exc
    return pinocchio


@contextmanager
def _stderr_captured() -> Iterator[list[str]]:
    """Capture what C++ code writes to file descriptor 2 during the block (urdfdom prints its
    parse errors there, several lines each): the lines are appended to the yielded list."""
    lines: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            lines.extend(tmp.read().decode(errors="replace").splitlines())


def read_urdf(path: str | Path) -> Any:
    """The ``pin.Model`` of the URDF file at ``path`` (kinematics and inertias; meshes are not
    read). A missing file or one pinocchio cannot read raises :class:`ProblemDefinitionError`
    with the parser's own reason (urdfdom's messages, which it would print to stderr)."""
    pin = _pinocchio()
    path = Path(path)
    if not path.is_file():
        raise ProblemDefinitionError(f"no URDF file at {str(path)!r}.", term="PinocchioArm",
                                     hint="pass the path of a .urdf file.")
    with _stderr_captured() as said:
        try:
            model, exc = pin.buildModelFromUrdf(str(path)), None
        except (RuntimeError, ValueError) as err:
            model, exc = None, err
    if exc is not None:
        why = [ln.strip().removeprefix("Error:").strip() for ln in said
               if ln.strip() and not ln.strip().startswith("at line ")]
        raise ProblemDefinitionError(
            f"pinocchio could not read the URDF {path.name}: "
            + ("; ".join(why) if why else str(exc)), term="PinocchioArm",
            hint="check that the file is a valid URDF.") from exc
    return model


def course_robot(name: str) -> PinocchioArm:
    """A fresh :class:`PinocchioArm` of a robot the course ships (``COURSE_ROBOTS``):
    ``"two-link"`` (the thesis's arm, ``dim = 2``), ``"three-link-planar"`` or ``"ur5"``
    (six joints, the tool flange's centre as a 3-D contact point)."""
    if name not in COURSE_ROBOTS:
        raise ProblemDefinitionError(f"unknown robot {name!r}.", term="course_robot",
                                     hint=f"use one of {sorted(COURSE_ROBOTS)}.")
    urdf, frame, axes = COURSE_ROBOTS[name]
    return PinocchioArm.from_urdf(ROBOTS_DIR / urdf, contact_frame=frame, plane_axes=axes)


class PinocchioArm:
    """A serial arm with revolute joints, from a pinocchio model (module docstring).

    Build it with :meth:`from_urdf`; the constructor takes an existing ``pin.Model``.

    Parameters
    ----------
    model: the pinocchio model (copied: the arm sets its gravity).
    contact_frame: name of the frame whose origin is the contact point.
    plane_axes: ``None`` (a 3-D contact point) or two distinct world axes ``(h, v)`` in
        ``{0, 1, 2}``, the 2-D point being ``(p[h], p[v])`` with ``v`` up.
    gravity: magnitude [m/s^2] of gravity, acting along minus the up axis.
    name: a label for messages and ``repr``.

    Attributes
    ----------
    n: joints; dim: 2 or 3; model: the ``pin.Model``; frame_id: the contact frame's index;
    axes: the world axes of the contact point's coordinates ``(dim,)``;
    joint_names: ``(n,)`` names from the URDF.
    """

    def __init__(self, model: Any, contact_frame: str,
                 plane_axes: tuple[int, int] | None = None, gravity: float = 9.81,
                 name: str = "pinocchio arm") -> None:
        pin = _pinocchio()
        self.name = str(name)
        if not (isinstance(gravity, int | float) and np.isfinite(gravity) and gravity >= 0):
            raise ProblemDefinitionError(f"gravity = {gravity!r} must be a finite number >= 0.",
                                         term=self.name, hint="9.81 m/s^2 on Earth, 0 for none.")
        self.model = model.copy()
        self._plane_axes, self._gravity = plane_axes, gravity  # for __reduce__
        self._check_joints()
        self.n = int(self.model.nv)
        self.axes = self._check_axes(plane_axes)
        self.dim = int(self.axes.shape[0])
        up = np.zeros(3)
        up[self.axes[-1]] = 1.0
        self.model.gravity = pin.Motion(-float(gravity) * up, np.zeros(3))
        if not isinstance(contact_frame, str) or not self.model.existFrame(contact_frame):
            names = [f.name for f in self.model.frames]
            raise ProblemDefinitionError(
                f"the model has no frame {contact_frame!r}.", term=self.name,
                hint=f"pass contact_frame as one of {names}.")
        self.contact_frame = contact_frame
        self.frame_id = int(self.model.getFrameId(contact_frame))
        self._check_serial()
        self.joint_names = tuple(self.model.names[1:])
        self._pin = pin
        self._lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        self.data = self.model.createData()
        self._batch: tuple[Any, np.ndarray, np.ndarray] | None = None  # see _batch_kinematics
        self._lower = np.tril_indices(self.n, -1)
        if self.dim == 2:
            self._check_planar()

    @classmethod
    def from_urdf(cls, path: str | Path, contact_frame: str,
                  plane_axes: tuple[int, int] | None = None,
                  gravity: float = 9.81) -> PinocchioArm:
        """Build the arm from the URDF file at ``path`` (kinematics and inertias; meshes are
        not read). Arguments as in the class docstring."""
        path = Path(path)
        return cls(read_urdf(path), contact_frame, plane_axes=plane_axes, gravity=gravity,
                   name=path.stem)

    def __reduce__(self) -> tuple[type, tuple[Any, ...]]:
        """Pickle as the constructor's arguments (``pin.Model`` pickles; the workspace and
        the pinocchio module do not): a parallel worker rebuilds its own workspace."""
        return (type(self), (self.model, self.contact_frame, self._plane_axes, self._gravity,
                             self.name))

    def __repr__(self) -> str:
        return (f"PinocchioArm({self.name!r}, n={self.n}, contact_frame={self.contact_frame!r}, "
                f"dim={self.dim})")

    # ------------------------------------------------------------------ validation
    def _check_joints(self) -> None:
        m = self.model
        if m.nq != m.nv:
            raise ProblemDefinitionError(
                f"the model has {m.nq} configuration coordinates for {m.nv} velocities.",
                term=self.name, hint="declare each joint 'revolute' with limits: pinocchio "
                "gives a 'continuous' or floating joint more than one coordinate.")
        for j in range(1, m.njoints):
            kind = m.joints[j].shortname()
            if kind not in REVOLUTE_JOINTS:
                raise ProblemDefinitionError(
                    f"joint {m.names[j]!r} is a {kind}; only one-axis revolute joints are "
                    "supported.", term=self.name,
                    hint="the arm protocol and the kinematic Hessian assume revolute joints.")
        if m.nv < 1:
            raise ProblemDefinitionError("the model has no joint.", term=self.name,
                                         hint="a URDF with at least one revolute joint.")

    def _check_axes(self, plane_axes: tuple[int, int] | None) -> np.ndarray:
        if plane_axes is None:
            return np.array([0, 1, 2])
        try:
            axes = [int(a) for a in plane_axes]
            ok = (len(axes) == 2 and axes[0] != axes[1] and set(axes) <= {0, 1, 2}
                  and all(float(a) == float(b) for a, b in zip(axes, plane_axes, strict=True)))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ProblemDefinitionError(
                f"plane_axes = {plane_axes!r} must be None or two distinct world axes in "
                "{0, 1, 2}.", term=self.name,
                hint="e.g. (0, 2) for an arm moving in the x-z plane with z up.")
        return np.array(axes)

    def _check_serial(self) -> None:
        parent = self.model.frames[self.frame_id].parentJoint
        support = set(self.model.supports[parent])
        loose = [self.model.names[j] for j in range(1, self.model.njoints) if j not in support]
        if loose:
            raise ProblemDefinitionError(
                f"joints {loose} do not move the contact frame {self.contact_frame!r}.",
                term=self.name, hint="the arm must be one chain from the base to the contact "
                "frame; pick the frame at its tip or remove the side branches.")

    def _check_planar(self) -> None:
        """The dropped world axis must not move with any joint (a few fixed poses)."""
        dropped = ({0, 1, 2} - set(self.axes.tolist())).pop()
        lim = self.joint_limits
        lo = np.where(np.isfinite(lim.lower), lim.lower, -np.pi)
        hi = np.where(np.isfinite(lim.upper), lim.upper, np.pi)
        poses = [np.zeros(self.n)] + [lo + (hi - lo) * f for f in (0.23, 0.61, 0.87)]
        for q in poses:
            J = self._jacobian6(q)[:3]
            scale = max(1.0, float(np.max(np.abs(J))))
            worst = float(np.max(np.abs(J[dropped])))
            if worst > PLANAR_TOL * scale:
                raise ProblemDefinitionError(
                    f"the contact point moves along world axis {dropped} (|dp/dq| = "
                    f"{worst:.3g} m/rad at q = {np.round(q, 3).tolist()}), so the arm is not "
                    f"planar in plane_axes = {tuple(self.axes.tolist())}.", term=self.name,
                    hint="pass the two world axes the arm moves in, or plane_axes=None.")

    # ------------------------------------------------------------------ helpers
    def _q(self, name: str, x: np.ndarray) -> np.ndarray:
        if type(x) is np.ndarray and x.dtype == np.float64 and x.ndim and x.shape[-1] == self.n:
            return x  # already valid (the simulator's hot path): skip building the message
        return check_vector(name, x, self.n, model=repr(self))

    def _map(self, fn: Callable[..., np.ndarray], out: tuple[int, ...],
             *args: np.ndarray) -> np.ndarray:
        """Apply the single-state ``fn`` over the broadcast leading dimensions of ``args``."""
        if all(a.ndim == 1 for a in args):  # one state (the simulator's hot path)
            return np.array(fn(*args), dtype=float).reshape(out)
        lead = np.broadcast_shapes(*(a.shape[:-1] for a in args))
        if not lead:
            return np.array(fn(*args), dtype=float).reshape(out)
        flat = [np.broadcast_to(a, lead + a.shape[-1:]).reshape(-1, a.shape[-1]) for a in args]
        res = np.empty((flat[0].shape[0],) + out)
        for i in range(res.shape[0]):
            res[i] = np.reshape(fn(*(f[i] for f in flat)), out)
        return res.reshape(lead + out)

    def _jacobian6(self, q: np.ndarray) -> np.ndarray:
        pin, m, d = self._pin, self.model, self.data
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacement(m, d, self.frame_id)
        return pin.getFrameJacobian(m, d, self.frame_id, self._lwa)

    def _mass_one(self, q: np.ndarray) -> np.ndarray:
        # pinocchio's CRBA fills the upper triangle (its Python binding mirrors it today);
        # mirror it here too rather than rely on the binding
        M = np.array(self._pin.crba(self.model, self.data, q), dtype=float)
        M[self._lower] = M.T[self._lower]
        return M

    def _placement(self, q: np.ndarray) -> Any:
        """The contact frame's world placement (``pin.SE3``) after ``forwardKinematics``
        (which also leaves every joint's placement in ``data.oMi``)."""
        pin, m, d = self._pin, self.model, self.data
        pin.forwardKinematics(m, d, q)
        return pin.updateFramePlacement(m, d, self.frame_id)

    def _position_one(self, q: np.ndarray) -> np.ndarray:
        return self._placement(q).translation[self.axes]

    def _batch_kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(S, n) ->`` the contact points ``(S, 3)`` and the frame Jacobians ``(S, 6, n)``
        of a batch of states, one ``computeJointJacobians`` per state (it runs the forward
        kinematics too). The arm's workspace keeps the last batch, as pinocchio's ``data``
        keeps the last state: an optimiser asks for the value, the Jacobian and the Hessian
        of the same trajectory one after the other, and they then cost one pass. The key is
        the states' bytes, so a result never comes from other numbers."""
        key = (q.shape, q.tobytes())
        if self._batch is not None and self._batch[0] == key:
            return self._batch[1], self._batch[2]
        P, J6 = np.empty((q.shape[0], 3)), np.empty((q.shape[0], 6, self.n))
        for i, x in enumerate(q):
            J6[i] = self._jacobian6(x)
            P[i] = self.data.oMf[self.frame_id].translation
        self._batch = (key, P, J6)
        return P, J6

    def _hessians(self, q: np.ndarray) -> np.ndarray:
        """``(S, n) -> (S, dim, n, n)``: pinocchio's Jacobian state by state, the cross
        products of the closed form (module docstring) for all states at once."""
        n = self.n
        J6 = self._batch_kinematics(q)[1]  # (S, 6, n)
        lin, ang = np.swapaxes(J6[:, :3], 1, 2), np.swapaxes(J6[:, 3:], 1, 2)  # (S, n, 3)
        C = np.cross(ang[:, :, None, :], lin[:, None, :, :])  # C[s, j, k] = a_j x J_k
        upper = np.triu(np.ones((n, n), dtype=bool))[None, :, :, None]
        C = np.where(upper, C, np.swapaxes(C, 1, 2))  # row j <= column k in the chain
        return np.moveaxis(C, -1, 1)[:, self.axes]

    def _forward_one(self, q: np.ndarray, dq: np.ndarray, u: np.ndarray,
                     f: np.ndarray | None = None) -> np.ndarray:
        if f is not None:
            u = u + self._jacobian6(q)[:3][self.axes].T @ f
        return self._pin.aba(self.model, self.data, q, dq, u)

    # ------------------------------------------------------------------ the protocol
    @property
    def joint_limits(self) -> JointLimits:
        """The URDF's joint limits [rad]; torque limits [N m] are its ``effort`` values when
        every joint states a positive finite one, else ``None`` (URDF's ``effort="0"`` means
        unknown)."""
        effort = np.asarray(self.model.effortLimit, dtype=float)
        torque = effort if np.all(np.isfinite(effort) & (effort > 0)) else None
        return JointLimits(lower=np.array(self.model.lowerPositionLimit, dtype=float),
                           upper=np.array(self.model.upperPositionLimit, dtype=float),
                           torque=torque)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``M(q)`` [kg m^2] (``crba``), ``(..., n) -> (..., n, n)``."""
        return self._map(self._mass_one, (self.n, self.n), self._q("q", q))

    def bias(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``F(q, dq) = C dq + G`` [N m] (``nonLinearEffects``), ``-> (..., n)``."""
        pin = self._pin
        return self._map(lambda a, b: pin.nonLinearEffects(self.model, self.data, a, b),
                         (self.n,), self._q("q", q), self._q("dq", dq))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """``G(q)`` [N m] (``computeGeneralizedGravity``), ``(..., n) -> (..., n)``."""
        pin = self._pin
        return self._map(lambda a: pin.computeGeneralizedGravity(self.model, self.data, a),
                         (self.n,), self._q("q", q))

    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        """The contact point ``p(q)`` [m] in world axes ``axes``, ``(..., n) -> (..., dim)``."""
        q = self._q("q", q)
        if q.ndim == 1:  # one state (the simulator's hot path)
            return self._position_one(q)
        P = self._batch_kinematics(q.reshape(-1, self.n))[0]
        return P[:, self.axes].reshape(q.shape[:-1] + (self.dim,))

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """``J = dp/dq`` [m/rad] (``LOCAL_WORLD_ALIGNED``), ``(..., n) -> (..., dim, n)``."""
        q = self._q("q", q)
        if q.ndim == 1:
            return np.array(self._jacobian6(q)[:3][self.axes], dtype=float)
        J6 = self._batch_kinematics(q.reshape(-1, self.n))[1]
        return J6[:, :3][:, self.axes].reshape(q.shape[:-1] + (self.dim, self.n))

    def kinematic_hessian(self, q: np.ndarray) -> np.ndarray:
        """``H[i, j, k] = d^2 p_i / dq_j dq_k`` [m/rad^2], ``(..., n) -> (..., dim, n, n)``."""
        q = self._q("q", q)
        return self._hessians(q.reshape(-1, self.n)).reshape(q.shape[:-1]
                                                             + (self.dim, self.n, self.n))

    def joint_origins(self, q: np.ndarray) -> np.ndarray:
        """World positions [m] of the arm's skeleton, for drawing it: the origin of every
        joint in chain order, then the contact point, ``(..., n) -> (..., n + 1, 3)``, in
        all three world axes whatever ``dim`` (``forwardKinematics``)."""
        return self._map(self._origins_one, (self.n + 1, 3), self._q("q", q))

    def skeleton(self, q: np.ndarray) -> np.ndarray:
        """The arm drawn as points in the contact point's coordinates [m]: every joint's
        origin, then the contact point, ``(..., n) -> (..., n + 1, dim)`` (the world axes
        ``axes`` of :meth:`joint_origins`)."""
        return self.joint_origins(q)[..., self.axes]

    def contact_rotation(self, q: np.ndarray) -> np.ndarray:
        """The contact frame's orientation ``R`` in the world, ``(..., n) -> (..., 3, 3)``:
        column ``k`` is the frame's axis ``k`` in world coordinates (e.g. the UR5's ``"ee"``:
        column 2 points out of the tool flange)."""
        return self._map(self._rotation_one, (3, 3), self._q("q", q))

    def _origins_one(self, q: np.ndarray) -> np.ndarray:
        contact = self._placement(q).translation
        joints = [self.data.oMi[j].translation for j in range(1, self.model.njoints)]
        return np.array([*joints, contact], dtype=float)

    def _rotation_one(self, q: np.ndarray) -> np.ndarray:
        return np.array(self._placement(q).rotation, dtype=float)

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, u: np.ndarray,
                         f_ext: np.ndarray | None = None) -> np.ndarray:
        """``ddq = M^-1 (u + J^T f_ext - F)`` [rad/s^2] (``aba``), ``-> (..., n)``.

        ``u`` [N m] ``(..., n)``; ``f_ext`` [N] ``(..., dim)`` on the contact point or None.
        """
        if (f_ext is None and type(q) is type(dq) is type(u) is np.ndarray
                and q.shape == dq.shape == u.shape == (self.n,)
                and q.dtype == dq.dtype == u.dtype == np.float64):
            # one state without a force (the simulator's RK4 stages): aba returns a new
            # array, so the checks and the broadcasting of _map are all that is skipped
            return self._pin.aba(self.model, self.data, q, dq, u)
        args = [self._q("q", q), self._q("dq", dq), self._q("u", u)]
        if f_ext is not None:
            args.append(check_vector("f_ext", f_ext, self.dim, model=repr(self)))
        return self._map(self._forward_one, (self.n,), *args)

    def forward_dynamics_derivatives(self, q: np.ndarray, dq: np.ndarray, u: np.ndarray
                                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Forward dynamics at one state without an external force, and its derivatives.

        ``q`` [rad], ``dq`` [rad/s], ``u`` [N m], each ``(n,)``. Returns ``ddq`` ``(n,)``
        [rad/s^2] and ``d ddq/dq`` [1/s^2], ``d ddq/d dq`` [1/s] and ``d ddq/du = M^-1``
        [1/(kg m^2)], each ``(n, n)`` (pinocchio's ``computeABADerivatives``; new arrays).
        What the simulator's tangent-linear one-period map needs
        (:meth:`acmpc_lib.arm.simulator.Simulator.one_period_sensitivity`);
        ``tests/arm/test_pinocchio_arm.py`` checks it against central differences of
        :meth:`forward_dynamics`.
        """
        q, dq, u = self._q("q", q), self._q("dq", dq), self._q("u", u)
        if q.shape != (self.n,) or dq.shape != (self.n,) or u.shape != (self.n,):
            raise ProblemDefinitionError(
                f"forward_dynamics_derivatives takes one state: q, dq, u of shape ({self.n},)"
                f", got {q.shape}, {dq.shape}, {u.shape}.", term=self.name,
                hint="call it once per state.")
        d_q, d_dq, d_u = self._pin.computeABADerivatives(self.model, self.data, q, dq, u)
        return self.data.ddq.copy(), d_q.copy(), d_dq.copy(), d_u.copy()

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """``u = M ddq + F`` [N m] (``rnea``), ``-> (..., n)``."""
        pin = self._pin
        return self._map(lambda a, b, c: pin.rnea(self.model, self.data, a, b, c), (self.n,),
                         self._q("q", q), self._q("dq", dq), self._q("ddq", ddq))

    def kinetic_energy(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``T = 1/2 dq^T M dq`` [J] (``computeKineticEnergy``), ``-> (...)``."""
        pin = self._pin
        return self._map(lambda a, b: pin.computeKineticEnergy(self.model, self.data, a, b),
                         (), self._q("q", q), self._q("dq", dq))

    def potential_energy(self, q: np.ndarray) -> np.ndarray:
        """Gravitational energy [J] (``computePotentialEnergy``; zero at the world origin's
        height), ``-> (...)``."""
        pin = self._pin
        return self._map(lambda a: pin.computePotentialEnergy(self.model, self.data, a), (),
                         self._q("q", q))

    def energy(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Total mechanical energy ``T + V`` [J], ``-> (...)``."""
        return self.kinetic_energy(q, dq) + self.potential_energy(q)

    def table_distance(self, q: np.ndarray, height: float) -> np.ndarray:
        """``p(q)[-1] - height`` [m] (negative = below the table), ``(..., n) -> (...)``."""
        return self.forward_kinematics(q)[..., -1] - float(height)

    def table_distance_jacobian(self, q: np.ndarray) -> np.ndarray:
        """Gradient of :meth:`table_distance` [m/rad], ``(..., n) -> (..., n)``."""
        return self.jacobian(q)[..., -1, :]

    def table_distance_hessian(self, q: np.ndarray) -> np.ndarray:
        """Hessian of :meth:`table_distance` [m/rad^2], ``(..., n) -> (..., n, n)``."""
        return self.kinematic_hessian(q)[..., -1, :, :]
