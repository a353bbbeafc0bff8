"""Line-of-sight avoidance: the camera keeps the leader's tool in sight (beyond the thesis).

The sight segment from the camera c to a target p (:mod:`escort.sensing.sight`) is treated
as a virtual link of the follower whose only controllable end is the camera. A body near the
segment repels it like an obstacle repels a link: the distance field (5.1) on the sight
clearance d gives a force F n at the segment's witness point w (n from the body to the
segment), which maps to joint space through the witness point's Jacobian and to the end
effector as every link force does (5.33):

    tau_s = sum_i J_w,i^T F_i n_i,        W_s = J^-T tau_s  (damped inverse).

The witness point moves with the camera only: with p fixed, u = (p - c) / |p - c| and
lambda the witness's place on c -> p (0 at the camera), a point at a fixed distance from the
camera (the segment's inside, and its camera end) moves by u u^T dc + (1 - lambda) (I - u u^T)
dc, the target end by (1 - lambda) (I - u u^T) dc; so

    J_w = (1 - lambda) (I - u u^T) J_c + chi u u^T J_c,    chi = 0 at the target end, else 1,

with J_c = J_v - [c - x]x J_omega the camera point's Jacobian (3.32). For an interior witness
n is perpendicular to u, and the push moves the camera perpendicular to the line of sight,
that is along the sphere around the target: the line of sight swings about the target and
goes around the occluder. A follower capsule near the segment is a self pair (6.11): J_w
minus the capsule point's Jacobian. n^T J_w (minus the capsule's) is the gradient of the
sight clearance with respect to q (tested by finite differences).

**The target's end** is left to the target: a pair whose witness is the segment's end at
the target gets no push. The camera's lever there, 1 - lambda = target_margin / |p - c|,
vanishes with the margin, and the bodies nearest that end are the target's own
surroundings (the leader's wrist behind its tool): a push there would only bias the
viewpoint. An occluder anywhere along the segment has an interior witness.

**Priority** (no collision first, then clear view, then the nominal viewpoint):

- the collision fields are left as they are (never scaled);
- the sight push never drives a collision pair closer: with c_j = (J J^T + k^2 I)^-1 J g_j the
  end-effector direction that moves pair j apart (g_j its joint-space push direction,
  J_p^T n; for a self pair both sides' sum; for a joint near its limit the joint's unit
  vector), W_s is replaced by its Euclidean projection onto the cone {W : c_j^T W >= 0}
  of every pair and joint limit that pushes this step (:func:`project_to_cone`, an exact
  active-set solution of this small quadratic program);
- the sight field grows without bound as d -> 0 (up to its cap), while the tracking pull
  is kp |e|: the camera settles where the two balance, at a positive sight clearance,
  and returns to the nominal viewpoint when the occluder leaves (the projected-error idea:
  the viewpoint is tracked in every direction the occluder leaves free).

**Giving way to moving occluders** (``give_way``): pushed straight away from a ball that
crosses it, the line runs ahead of the ball (and the camera with it) until the tracking
pull wins and drags it around the ball; the shortest way around is to let the ball pass.
For a body moving across the line of sight (velocity w perpendicular to it), the push
direction is n without its component along w, weighted by |w| / (|w| + 0.05 m/s) and
renormalized: the line steps aside, perpendicular to the body's motion. Never against n
(n'^T n >= 0), so the push still never closes the pair; a body at rest (a pillar, around
which the line must move against the leader's motion) keeps n.

**Through an occluder** (d <= 0, the line blocked): the push is the cap, fading linearly to
zero at a depth of ``max_depth``: a line just cut by a passing forearm is pushed out the
nearest way, a line deep inside an occluder that leaves no viewpoint nearby is left alone
(the camera keeps its nominal viewpoint, and the occlusion is reported).

**Letting go** (``max_angle``): the camera may leave its nominal viewpoint to keep the line
clear only within a viewing freedom, the angle at the target between its viewing direction
and the nominal one. A static occluder the leader's tool passes behind (a pillar) holds the
line on the side it met it; when the tool has gone past, the nominal viewpoint is on the
other side, and holding on would leave the camera pinned ever further off it (a local
minimum of the fields, as a wall's for a link). Beyond ``max_angle`` the term lets go: no
push, the camera returns to its nominal viewpoint by the shortest way, through the
occluder's shadow (a short occlusion, reported), and the term holds again once the line
has been blocked and is clear again (it crossed), or the camera is back within a tenth of
``max_angle`` with a clear line (the occluder went away).

**Aim** (``aim``): with the camera off its nominal viewpoint, the look-at orientation
reference would point the camera past the target; :meth:`ClearView.aim` replaces the
reference's orientation by the look-at frame from the camera's actual position (z_cam
towards the target, x horizontal, the camera's mount rotation undone), with its angular
velocity from the actual velocities of the camera and the target and its acceleration with
the camera's reference acceleration standing in for its own (unknown within the step). With
the camera on its reference it is the nominal orientation.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from escort.control.avoidance import AvoidanceOutput
from escort.control.inverse import DampedInverse
from escort.control.objective import look_frame
from escort.control.orientation import OrientationError
from escort.control.repulsion import DistanceField, JointLimitField
from escort.errors import ControlError
from escort.robots.model import Kinematics
from escort.sensing.coal_pairs import SELF_KEY, SELF_OTHER_SIDE
from escort.sensing.contacts import Contacts
from escort.sensing.sight import Sight, SightContacts
from escort.spatial import MovingFrame, cross3, skew3

__all__ = ["ClearView", "ClearViewOutput", "project_to_cone", "sight_jacobians"]

_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)

#: Smallest lever 1 - lambda a witness is given (one at the target itself has none).
MIN_LEVER = 1e-3

#: Speed [m/s] of a body across the line of sight at which half of the push's component
#: along its motion is given up (``give_way``).
GIVE_WAY_SPEED = 0.05


class ClearViewOutput(NamedTuple):
    """The line-of-sight term of one step.

    ``W`` (6,) [m/s^2, rad/s^2] the push mapped to the end effector after the priority
    projection; ``W_free`` (6,) before it; ``force`` (P,) [m/s^2] the field per sight pair;
    ``constraints`` the number of collision pairs and joint limits it was projected against;
    ``command`` the avoidance terms the follower law gets (the collision terms plus W);
    ``holding`` whether the term holds the line of sight (False: it has let go, module
    docstring); ``view_angle`` [rad] the angle at the target between the camera's viewing
    direction and the nominal one (0 without a nominal viewpoint).
    """

    W: np.ndarray
    W_free: np.ndarray
    force: np.ndarray
    constraints: int
    command: AvoidanceOutput
    holding: bool = True
    view_angle: float = 0.0


def project_to_cone(w: np.ndarray, C: np.ndarray) -> np.ndarray:
    """The point of the cone {x : C x >= 0} nearest to ``w`` (Euclidean), C (m, n).

    By Moreau's decomposition, x = w + C^T lambda with lambda >= 0 the non-negative least
    squares solution of min |C^T lambda + w|: its optimality conditions are exactly the
    projection's (C x >= 0, lambda >= 0, lambda_j (C x)_j = 0). Solved by Lawson and
    Hanson's active-set method, which ends after finitely many steps with the exact solution
    (up to rounding) for the handful of rows a step has.
    """
    x = np.array(w, dtype=float)
    if len(C) == 0 or np.all(C @ x >= 0.0):
        return x
    return x + C.T @ nonnegative_least_squares(C.T, -x)


def nonnegative_least_squares(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """argmin over lambda >= 0 of |A lambda - b| (Lawson and Hanson, 1974, algorithm NNLS),
    A (n, m), b (n,); at most 3 m outer steps."""
    m = A.shape[1]
    passive = np.zeros(m, dtype=bool)
    x = np.zeros(m)
    tol = 10.0 * np.finfo(float).eps * max(A.shape) * max(1.0, float(np.abs(A).sum(axis=0).max()))
    gradient = A.T @ (b - A @ x)
    for _ in range(3 * m):
        free = ~passive & (gradient > tol)
        if not free.any():
            break
        passive[int(np.argmax(np.where(free, gradient, -np.inf)))] = True
        while True:
            z = np.zeros(m)
            z[passive] = np.linalg.lstsq(A[:, passive], b, rcond=None)[0]
            if np.all(z[passive] > tol):
                x = z
                break
            shrink = passive & (z <= tol)
            alpha = float(np.min(x[shrink] / (x[shrink] - z[shrink])))
            x = x + alpha * (z - x)
            passive &= x > tol
            x[~passive] = 0.0
        gradient = A.T @ (b - A @ x)
    return x


def sight_jacobians(
    kin: Kinematics, camera_point: np.ndarray, sight: Sight, contacts: SightContacts
) -> np.ndarray:
    """(P, 3, nq) Jacobians of the sight pairs' relative witness motion (module docstring):
    J_w of the witness on the segment, minus the follower capsule point's Jacobian for a
    follower capsule; n^T of it is the gradient of the pair's clearance in q."""
    J = kin.J
    r = camera_point - kin.x
    J_c = J[:3] - skew3(r) @ J[3:]  # camera point (3.32)
    u = sight.targets[contacts.target] - camera_point  # (P, 3)
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    lever = 1.0 - contacts.lam  # (P,)
    chi = np.where(contacts.target_end, 0.0, 1.0)
    # (1 - lambda) (I - u u^T) J_c + chi u u^T J_c
    #   = (1 - lambda) J_c + (chi - (1 - lambda)) u (u^T J_c)
    along = u @ J_c  # (P, nq)
    out = lever[:, None, None] * J_c[None] + (chi - lever)[:, None, None] * (
        u[:, :, None] * along[:, None, :]
    )
    mine = contacts.capsule >= 0
    if mine.any():
        out[mine] -= kin.point_jacobians(contacts.capsule[mine], contacts.other_point[mine])
    return out


class ClearView:
    """The line-of-sight term (module docstring).

    ``field`` the distance field (5.1) on the sight clearance (its cap bounds each pair's
    commanded push) [m/s^2]; ``camera_offset`` (3,) [m] the camera's position in the tool
    frame and ``camera_rotation`` (3, 3) its axes in the tool frame (the mount); ``inverse``
    the follower law's singularity-robust inverse (:class:`~escort.control.inverse.DampedInverse`;
    default: one with the default damping), so that the push maps as the follower law's
    terms do; ``priority`` project the push
    against the collision pairs and joint limits that push (False: add it as it is);
    ``joint_limits`` the avoidance law's joint-limit field, if any; ``up`` (3,) the look-at
    objective's up (the aimed frame's x is z x up); ``max_depth`` [m] the depth through an
    occluder at which the push has faded out; ``give_way`` turn the push across a moving
    occluder's motion; ``max_angle`` [rad] the viewing freedom, beyond which the term lets go
    (module docstring). The let-go state makes the term stateful: one per run.
    """

    def __init__(
        self,
        field: DistanceField,
        *,
        camera_offset: np.ndarray | None = None,
        inverse: DampedInverse | None = None,
        priority: bool = True,
        joint_limits: JointLimitField | None = None,
        up: np.ndarray | None = None,
        camera_rotation: np.ndarray | None = None,
        max_depth: float = 0.1,
        give_way: bool = True,
        max_angle: float = math.inf,
    ) -> None:
        if field.max_force is None:
            raise ControlError("clear_view: the sight field needs a cap (max_force)")
        if not max_depth > 0.0:
            raise ControlError(f"clear_view: max_depth must be positive, got {max_depth}")
        self.field = field
        if not max_angle > 0.0:
            raise ControlError(f"clear_view: max_angle must be positive, got {max_angle}")
        self.max_depth = float(max_depth)
        self.give_way = bool(give_way)
        self.max_angle = float(max_angle)
        self.holding, self._blocked = True, False
        self.reach = field.rho0
        self.offset = np.zeros(3) if camera_offset is None else np.asarray(camera_offset, float)
        self.inverse = DampedInverse() if inverse is None else inverse
        self.priority = bool(priority)
        self.joint_limits = joint_limits
        self.up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, float)
        self.mount_rotation = np.eye(3) if camera_rotation is None else camera_rotation

    # ---- the orientation reference ----------------------------------------------------------

    def aim(
        self,
        reference: MovingFrame,
        kin: Kinematics,
        target: tuple[np.ndarray, np.ndarray, np.ndarray],
    ) -> MovingFrame:
        """``reference`` with its orientation looking at the target (x, v, a) [m, m/s,
        m/s^2] from the camera's actual position (module docstring); the reference as it is
        when the camera is on the target or looks along ``up`` (the roll is undefined)."""
        R, w = kin.R, kin.v[3:]
        r_c = R @ self.offset
        c = kin.x + r_c
        c_dot = kin.v[:3] + cross3(w, r_c)
        c_ddot = reference.a + cross3(reference.domega, r_c) + cross3(w, cross3(w, r_c))
        p, p_dot, p_ddot = target
        g, g_dot, g_ddot = p - c, p_dot - c_dot, p_ddot - c_ddot
        rho = float(np.linalg.norm(g))
        if rho < 1e-9:
            return reference
        z = g / rho
        S = np.eye(3) - np.outer(z, z)
        dz = S @ g_dot / rho
        rho_dot = float(z @ g_dot)
        dS = -(np.outer(dz, z) + np.outer(z, dz))
        ddz = (dS @ g_dot + S @ g_ddot) / rho - S @ g_dot * rho_dot / rho**2
        try:
            R_look, omega, domega = look_frame(z, dz, ddz, self.up)
        except ControlError:  # looking straight along up: no roll, keep the nominal frame
            return reference
        return reference._replace(R=R_look @ self.mount_rotation.T, omega=omega, domega=domega)

    # ---- the push ---------------------------------------------------------------------------

    def compute(
        self,
        kin: Kinematics,
        sight: Sight,
        collision: AvoidanceOutput,
        contacts: Contacts | None,
        orientation: OrientationError | None,
        nominal_camera: np.ndarray | None = None,
    ) -> ClearViewOutput:
        """The term for the evaluated state ``kin`` and the step's ``sight`` (its contacts
        within the field's rho0), given the step's collision avoidance terms and contacts
        (the term needs collision avoidance: no collision comes first), the orientation
        error (for F_o, 5.34) and the nominal viewpoint ``nominal_camera`` (3,) [m] (the
        camera's position at the objective's reference; None: never let go)."""
        sc = sight.contacts
        W_free = np.zeros(6)
        C = np.zeros((0, 6))
        F = np.zeros(0)
        angle = 0.0 if nominal_camera is None else self.angle_from(sight, nominal_camera)
        holding = self._hold(sight, angle)
        if holding and sc is not None and len(sc.distance):
            lever = np.maximum(1.0 - sc.lam, MIN_LEVER)
            F = self.magnitude(sc.distance / lever)  # at the camera, on the camera-side gap
            F[sc.target_end] = 0.0  # the target's surroundings: no lever there (docstring)
            pushing = F > 0.0
            if pushing.any():
                sp = SightContacts(*(column[pushing] for column in sc))
                Jw = sight_jacobians(kin, sight.camera[:3, 3], sight, sp)
                n = self.directions(sight, sp) if self.give_way else sp.normal
                f = (F[pushing] / lever[pushing])[:, None] * n  # at the witness points
                tau = np.einsum("pij,pi->j", Jw, f)
                G = self._constraint_directions(kin, contacts, collision) if self.priority else None
                W_free, C = self._to_task(kin, tau, G)
        W, m = W_free, 0
        if self.priority and W_free.any():
            m = len(C)
            W = project_to_cone(W_free, C)
        command = combine(collision, W, orientation)
        return ClearViewOutput(W, W_free, F, m, command, holding, angle)

    @staticmethod
    def angle_from(sight: Sight, nominal_camera: np.ndarray) -> float:
        """The angle [rad] at the first target between the directions to the camera and to
        the nominal viewpoint ``nominal_camera`` (3,) [m]."""
        p = sight.targets[0]
        a, b = sight.camera[:3, 3] - p, np.asarray(nominal_camera, dtype=float) - p
        norms = float(np.linalg.norm(a) * np.linalg.norm(b))
        if norms <= 0.0:
            return 0.0
        return math.acos(max(-1.0, min(1.0, float(a @ b) / norms)))

    def _hold(self, sight: Sight, angle: float) -> bool:
        """Whether the term holds the line of sight this step (module docstring: letting
        go beyond ``max_angle``, holding again once the line has been blocked and is clear,
        or the camera is back within a tenth of ``max_angle``)."""
        if self.holding:
            if angle > self.max_angle:
                self.holding, self._blocked = False, False
        elif not sight.all_clear:
            self._blocked = True
        elif self._blocked or angle <= 0.1 * self.max_angle:
            self.holding = True
        return self.holding

    def reset(self) -> None:
        """Forget the let-go state (a new run)."""
        self.holding, self._blocked = True, False

    def magnitude(self, d: np.ndarray) -> np.ndarray:
        """The push [m/s^2] at sight clearances ``d`` (P,) [m]: the capped field (5.1) on a
        clear line; through an occluder (d <= 0) the cap, fading linearly to zero at a
        depth of ``max_depth`` (module docstring)."""
        F = self.field(d, np.zeros_like(d))
        through = d <= 0.0
        if through.any():
            cap = float(self.field.max_force or 0.0)
            F[through] = cap * np.clip(1.0 + d[through] / self.max_depth, 0.0, 1.0)
        return F

    @staticmethod
    def directions(sight: Sight, contacts: SightContacts) -> np.ndarray:
        """(P, 3) the push directions: each normal n without the part along its body's own
        motion across the line of sight, w = (I - u u^T) v_body, weighted by
        |w| / (|w| + GIVE_WAY_SPEED) and renormalized (module docstring); n itself for
        bodies at rest or moving along the line."""
        out = contacts.normal.copy()
        c = sight.camera[:3, 3]
        for i in np.flatnonzero(
            np.einsum("pi,pi->p", contacts.other_velocity, contacts.other_velocity) > 0.0
        ):
            u = sight.targets[contacts.target[i]] - c
            u = u / np.linalg.norm(u)
            v = contacts.other_velocity[i]
            w = v - (v @ u) * u
            speed = float(np.linalg.norm(w))
            if speed <= 0.0:
                continue
            w_hat = w / speed
            n = contacts.normal[i]
            m = n - (speed / (speed + GIVE_WAY_SPEED)) * (n @ w_hat) * w_hat
            norm = float(np.linalg.norm(m))
            if norm > 1e-3:
                out[i] = m / norm
        return out

    def _to_task(
        self, kin: Kinematics, tau: np.ndarray, G: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(J^-T tau, the rows c_j = J^-T g_j of G (m, nq)) with the damped inverse (5.33),
        (J J^T + lambda^2 I)^-1 J (.), in one solve."""
        rhs = tau[:, None] if G is None or not len(G) else np.column_stack([tau, G.T])
        X = self.inverse.factor(kin).transpose_solve(rhs)
        return X[:, 0], X[:, 1:].T

    def _constraint_directions(
        self, kin: Kinematics, contacts: Contacts | None, collision: AvoidanceOutput
    ) -> np.ndarray:
        """(m, nq) the joint-space directions g_j that move each pushing collision pair
        apart (J_p^T n; self pairs: both sides together) and each joint away from a limit
        whose field pushes (its unit vector)."""
        rows: list[np.ndarray] = []
        if contacts is not None and len(contacts.distance):
            pushing = collision.force > 0.0
            if pushing.any():
                rows.extend(self._pair_directions(kin, contacts, pushing))
        if self.joint_limits is not None:
            u_c = self.joint_limits(kin.q)
            for j in np.flatnonzero(u_c).tolist():
                e = np.zeros(len(kin.q))
                e[j] = np.sign(u_c[j])
                rows.append(e)
        return np.array(rows) if rows else np.zeros((0, len(kin.q)))

    @staticmethod
    def _pair_directions(kin: Kinematics, contacts: Contacts, pushing: np.ndarray) -> np.ndarray:
        """(m, nq) joint-space push directions J_p^T n of the pushing pairs, a self pair's
        two contacts summed into one."""
        idx = np.flatnonzero(pushing)
        on_capsule = contacts.capsule[idx] >= 0
        Jp = np.empty((len(idx), 3, len(kin.q)))
        if on_capsule.any():
            Jp[on_capsule] = kin.point_jacobians(
                contacts.capsule[idx][on_capsule], contacts.point[idx][on_capsule]
            )
        if (~on_capsule).any():
            Jp[~on_capsule] = kin.J[:3]
        g = np.einsum("pij,pi->pj", Jp, contacts.normal[idx])
        keys = contacts.key[idx]
        pair = np.where(keys >= SELF_KEY + SELF_OTHER_SIDE, keys - SELF_OTHER_SIDE, keys)
        out: dict[int, np.ndarray] = {}
        for row, key in enumerate(pair.tolist()):
            out[key] = out[key] + g[row] if key in out else g[row].copy()
        return np.array(list(out.values()))


def combine(
    collision: AvoidanceOutput, W: np.ndarray, orientation: OrientationError | None
) -> AvoidanceOutput:
    """The follower law's avoidance terms: the collision terms plus the sight push ``W``
    (6,): W_p in the position loop, F_o = B^-1 R^T W_o in the orientation loop (5.34);
    the projector loses the push's direction (the projected error is the part of e the
    occluder leaves free, as (6.11) for a contact)."""
    if not W.any():
        return collision
    extra_orientation = collision.extra_orientation
    if orientation is not None:
        F_o = orientation.B_inverse_times(orientation.R.T @ W[3:])
        extra_orientation = F_o if extra_orientation is None else extra_orientation + F_o
    P = collision.projector
    m = P @ W[:3]
    norm2 = float(m @ m)
    if norm2 > 1e-24:
        P = P - np.outer(m, m) / norm2
    W_total = collision.W + W
    norm = float(np.linalg.norm(W_total[:3]))
    return collision._replace(
        extra_position=collision.extra_position + W[:3],
        extra_orientation=extra_orientation,
        W=W_total,
        projector=P,
        normal=W_total[:3] / norm if norm > 0.0 else np.zeros(3),
    )
