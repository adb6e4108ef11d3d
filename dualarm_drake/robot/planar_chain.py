"""The kinematics of a planar chain of revolute joints about z (a revolute
arm, config.ArmConfig kind "revolute"), in closed form:

    phi_k = phi_0 + o_k + s_1 q_1 + ... + s_k q_k     (link k's direction)
    p(q)  = b + sum_k L_k (cos phi_k, sin phi_k)
    J(q)  = dp/dq:  column j = s_j sum_(k >= j) L_k (-sin phi_k, cos phi_k)
    Jd qd = -sum_k L_k (cos phi_k, sin phi_k) (s_1 qd_1 + ... + s_k qd_k)^2

with b the first joint's axis (base_position), phi_0 the chain's direction
at q = 0 (base_angle), o_k link k's direction at q = 0 relative to phi_0
and s_k = +-1 joint k's axis along +-z. A generated arm is straight at q =
0 about +z (o = 0, s = 1); an arm of the user's model file takes them from
its model (chain_from_model). Written once, generic over floats, numpy arrays of
samples and pydrake symbolic expressions (arm_actuation.cos_sin), so the
controller's C++ blocks (the estimator, the contact geometry, tau_act =
tau' + J^T f_d) and the monitors read the same formula; robot/arm_model.py's
ArmModel reads the same quantities off a MultibodyPlant, and the two agree
to rounding (tests/test_arm_model.py).
"""

from __future__ import annotations

import dataclasses
import math
import typing

import numpy as np
from pydrake.multibody.tree import RevoluteJoint

from dualarm_drake.controller.generic import cos_sin
from dualarm_drake.scenario.validation import ScenarioError


@dataclasses.dataclass(frozen=True)
class PlanarChain:
    """A planar chain's kinematics (module docstring).

    Args:
        base: the first joint's axis b in the world [x, y] [m].
        angle: phi_0, the chain's direction at q = 0 [rad].
        lengths: the links' lengths L_k [m].
        elbow: the inverse kinematics' branch of a 2-link chain, +1 "up"
            (the elbow above the line from the base to the fingertip, in
            the world) or -1 "down".
        radius: the fingertip sphere's radius r [m].
        side: +1 for a fingertip pressing along +x (arm 0, the box's left
            face), -1 along -x (arm 1): the face normal n = side e_x of a
            level box (contact_jacobian).
        offsets: o_k, each link's direction at q = 0 relative to angle
            [rad]; None: a chain straight at q = 0 (all 0).
        signs: s_k, +1 for a joint about +z, -1 about -z; None: all +1.
        limits: each joint's (lower, upper) travel [rad] when the model
            file gives them; None: the arm's config (joint_lower/upper).
        velocity_limits: each joint's (lower, upper) rate [rad/s] as the
            model file gives them (+-inf where it gives none); None: an
            arm not from a file.
        effort_limits: each joint's actuator effort limit [N m] as the
            model file gives it (inf where it gives none); None likewise.
        joint_names: the file's joint names, in q's order; None likewise.
        model_file: the file's name, for messages; None likewise.
    """

    base: tuple
    angle: float
    lengths: tuple
    elbow: float = 1.0
    radius: float = 0.0
    side: float = 1.0
    offsets: typing.Optional[tuple] = None
    signs: typing.Optional[tuple] = None
    limits: typing.Optional[tuple] = None
    velocity_limits: typing.Optional[tuple] = None
    effort_limits: typing.Optional[tuple] = None
    joint_names: typing.Optional[tuple] = None
    model_file: typing.Optional[str] = None

    linear = False

    @property
    def num_joints(self) -> int:
        return len(self.lengths)

    def _sign(self, k):
        return 1.0 if self.signs is None else self.signs[k]

    def _signed(self, k, v):
        """s_k v (v itself for s_k = +1: a generated chain's expressions
        keep their form)."""
        return v if self._sign(k) == 1.0 else self._sign(k) * v

    def _angles(self, q):
        """phi_k of each link."""
        phi, out = self.angle, []
        for k in range(self.num_joints):
            phi = phi + self._signed(k, q[k])
            out.append(phi if self.offsets is None or self.offsets[k] == 0.0
                       else phi + self.offsets[k])
        return out

    def _directions(self, q):
        """(cos phi_k, sin phi_k) of each link."""
        return [cos_sin(phi) for phi in self._angles(q)]

    def fingertip(self, q):
        """p(q) [x, y]; q of n, or n x N samples (a 2 x N result)."""
        return self.joint_points(q)[-1]

    def joint_points(self, q):
        """The base, each joint's axis and the fingertip, (n + 1) x 2 (or
        (n + 1) x 2 x N for n x N samples of q)."""
        x, y = self.base[0], self.base[1]
        points = [np.array([x, y])]
        for L, (c, s) in zip(self.lengths, self._directions(q)):
            x, y = x + L * c, y + L * s
            points.append(np.array([x, y]))
        return points if isinstance(q, np.ndarray) and q.ndim == 2 else np.array(points)

    def jacobian(self, q) -> np.ndarray:
        """J(q) (2 x n)."""
        cols, sx, sy = [], 0.0, 0.0
        for L, (c, s) in reversed(list(zip(self.lengths, self._directions(q)))):
            sx, sy = sx - L * s, sy + L * c
            cols.append((sx, sy))
        cols.reverse()
        cols = [(self._signed(j, x), self._signed(j, y)) for j, (x, y) in enumerate(cols)]
        return np.array([[c[0] for c in cols], [c[1] for c in cols]])

    def contact_jacobian(self, q, theta=0.0) -> np.ndarray:
        """J_c(q) (2 x n): the Jacobian of the fingertip's point at its
        contact with the face of a box turned by theta, c + r n (n = side
        (cos theta, sin theta)): the sphere turns with its link (phi =
        phi_0 + sum q), so that point moves at J qd + (e_z x r n) phid,
        J_c = J + side r (-sin theta, cos theta) [1 ... 1] (side r e_y [1
        ... 1] on a level box). A force f at the contact loads the joints
        with J_c^T f, not J^T f: the two differ by the moment r n x f of
        the tangential force about the sphere's centre (docs/theory.md
        §7). Floats or symbolic."""
        J = self.jacobian(q)
        if isinstance(theta, float) and theta == 0.0:
            return np.array([list(J[0]), [v + self._signed(j, self.side * self.radius)
                                          for j, v in enumerate(J[1])]])
        c, s = cos_sin(theta)
        k = self.side * self.radius
        return np.array([[v - self._signed(j, k * s) for j, v in enumerate(J[0])],
                         [v + self._signed(j, k * c) for j, v in enumerate(J[1])]])

    def velocity(self, q, qd):
        """xd = J(q) qd."""
        return self.jacobian(q) @ np.asarray(qd)

    def jdot_qdot(self, q, qd):
        """Jd(q, qd) qd, the fingertip's acceleration at qdd = 0."""
        ax, ay, w = 0.0, 0.0, 0.0
        for k, (L, (c, s)) in enumerate(zip(self.lengths, self._directions(q))):
            w = w + self._signed(k, qd[k])
            ax, ay = ax - L * c * w * w, ay - L * s * w * w
        return np.array([ax, ay])

    def tip_angle(self, q):
        """phi_n = phi_0 + q_1 + ... + q_n, the last link's (and its
        fingertip sphere's) direction: a sphere that turns with its link
        rolls along a face it touches (docs/theory.md §7)."""
        return self._angles(q)[-1]

    def tip_rate(self, qd):
        """d phi_n / dt = s_1 qd_1 + ... + s_n qd_n."""
        w = 0.0
        for k in range(self.num_joints):
            w = w + self._signed(k, qd[k])
        return w

    def manipulability(self, q) -> float:
        """sqrt(det(J J^T)) (|det J| for 2 joints); for 3 joints |det [J;
        1 1 1]|, the fingertip's and its last link's direction together
        (L1 L2 |sin q2|): the posture held in J's null space loses its
        authority where the first two links straighten, which J's own
        figure does not see."""
        J = np.asarray(self.jacobian(np.asarray(q, float)), float)
        if self.num_joints == 3:
            return float(abs(np.linalg.det(np.vstack([J, [self._sign(k) for k in range(3)]]))))
        return float(math.sqrt(max(np.linalg.det(J @ J.T), 0.0)))

    def reach(self):
        """(r_min, r_max): the distances from the base the first two links
        can take their end (|L1 - L2|, L1 + L2): the fingertip's of a
        2-link chain, the wrist's of a 3-link one."""
        L1, L2 = self.lengths[:2]
        return abs(L1 - L2), L1 + L2

    def joint_positions(self, tip, theta=0.0) -> np.ndarray:
        """q with p(q) = tip on the chain's elbow branch (closed form). A
        3-link chain points its last link along the normal into the face of
        a box turned by theta (the posture its law holds in J's null space,
        arm_actuation.redundant_torques): the first two links reach its
        wrist, tip - L3 (cos psi, sin psi). Raises ValueError for a point
        out of reach."""
        if self.offsets is None and self.signs is None:
            return self._straight_joint_positions(tip, theta)
        straight = dataclasses.replace(self, offsets=None, signs=None)
        raw = straight._straight_joint_positions(tip, theta)   # relative link angles
        o = self.offsets or (0.0,) * self.num_joints
        return np.array([_wrap(self._sign(k) * (raw[k] - o[k] + (o[k - 1] if k else 0.0)))
                         for k in range(self.num_joints)])

    def _straight_joint_positions(self, tip, theta=0.0) -> np.ndarray:
        """joint_positions of the chain straight at q = 0 about +z: link
        k's direction relative to link k - 1's (link 1's to angle)."""
        if self.num_joints == 3:
            psi = theta + (0.0 if self.side > 0 else math.pi)
            L3 = self.lengths[2]
            wrist = (float(tip[0]) - L3 * math.cos(psi), float(tip[1]) - L3 * math.sin(psi))
            two = dataclasses.replace(self, lengths=self.lengths[:2])
            try:
                q1, q2 = two._straight_joint_positions(wrist)
            except ValueError as e:
                raise ValueError(f"its wrist, {L3:g} m behind the fingertip: {e}") from None
            return np.array([q1, q2, _wrap(psi - self.angle - q1 - q2)])
        if self.num_joints != 2:
            raise ValueError("PlanarChain.joint_positions: a chain of 2 or 3 links")
        L1, L2 = self.lengths
        dx, dy = float(tip[0]) - self.base[0], float(tip[1]) - self.base[1]
        d2 = dx * dx + dy * dy
        c2 = (d2 - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
        if not -1.0 <= c2 <= 1.0:
            lo, hi = self.reach()
            raise ValueError(f"the fingertip at {math.sqrt(d2):.4f} m from the base is out of "
                             f"reach [{lo:.4f}, {hi:.4f}] m")
        best = None
        for q2 in (math.acos(c2), -math.acos(c2)):
            q1 = math.atan2(dy, dx) - math.atan2(L2 * math.sin(q2), L1 + L2 * math.cos(q2))
            # the elbow's side of the base-fingertip line, > 0 above it
            ex, ey = L1 * math.cos(q1), L1 * math.sin(q1)
            side = (dx * ey - dy * ex) * (1.0 if dx >= 0.0 else -1.0)
            if best is None or self.elbow * side > self.elbow * best[0]:
                best = (side, q1, q2)
        _, q1, q2 = best
        return np.array([_wrap(q1 - self.angle), q2])

    def task_mass(self, H, q) -> np.ndarray:
        """M(q) = (J H^-1 J^T)^-1, the fingertip's apparent mass at q."""
        J = np.asarray(self.jacobian(np.asarray(q, float)), float)
        return np.linalg.inv(J @ np.linalg.solve(np.asarray(H, float), J.T))


def _wrap(a: float) -> float:
    """a in (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


def arm_kinematics(scenario, name, model):
    """Arm ``name``'s kinematics: LinearKinematics off its ArmModel
    ``model`` for the paper's prismatic arm, PlanarChain of its config for
    a revolute one, checked against the model at its probe configurations
    (a chain whose fingertip does not move as declared in the x-y plane is
    refused: ScenarioError, one line)."""
    a = getattr(scenario, name)
    if a.kind == "prismatic":
        try:
            return model.linear_kinematics()
        except ValueError as e:
            raise ScenarioError(f"{name}: must be an arm of prismatic joints ({e})") from None
    elbow, side = 1.0 if a.elbow == "up" else -1.0, 1.0 if name == "arm0" else -1.0
    if a.directives:
        chain = chain_from_model(model, elbow=elbow, radius=float(a.fingertip_radius), side=side,
                                 model_file=model_file_name(a))
        check_file_efforts(name, a, chain)
    else:
        chain = PlanarChain(base=tuple(float(v) for v in a.base_position),
                            angle=float(a.base_angle),
                            lengths=tuple(float(v) for v in a.link_lengths),
                            elbow=elbow, radius=float(a.fingertip_radius), side=side)
    for q in model.probe_configurations():
        if model.num_joints != chain.num_joints or not (
                np.allclose(model.fingertip(q), chain.fingertip(q), rtol=0, atol=1e-12)
                and np.allclose(model.jacobian(q), chain.jacobian(q), rtol=0, atol=1e-12)
                and abs(model.fingertip_z(q)) <= 1e-9):
            raise ScenarioError(f"{name}: its joints must move the fingertip in the x-y plane "
                                "at z = 0 as a planar chain about z (the model's fingertip "
                                "differs)")
    return chain


def model_file_name(arm) -> str:
    """The name of the model file an arm's directives add (config.ArmConfig
    .directives' add_model), for messages."""
    (url,) = [d.add_model.file for d in arm.directives if d.add_model]
    return url.rstrip("/").rsplit("/", 1)[-1]


def check_file_efforts(name, arm, chain) -> None:
    """The effort limits of an arm from a model file come from one place:
    arm_i.effort_limit must be null where the file gives any (as
    joint_lower/upper must be left where the file gives the travel), and
    an arm of 3 joints takes none (the distributor's effort rows are built
    for 2 joints an arm), neither from the scenario nor from the file.
    ScenarioError, one line, naming the file's joint."""
    given = [(j, e) for j, e in zip(chain.joint_names, chain.effort_limits) if math.isfinite(e)]
    where = (f"effort limit {given[0][1]:g} N m from {chain.model_file} joint '{given[0][0]}'"
             if given else "")
    if chain.num_joints == 3:
        if arm.effort_limit is not None:
            raise ScenarioError(f"{name}.effort_limit = {arm.effort_limit!r}: must be null for an "
                                "arm of 3 joints (the distributor's effort rows are built for "
                                "2 joints an arm)")
        if given:
            raise ScenarioError(f"{name}: {where}: must be absent for an arm of 3 joints (the "
                                "distributor's effort rows are built for 2 joints an arm; a URDF "
                                "<limit> without effort, an SDF without <effort>, is unlimited)")
    if given and arm.effort_limit is not None:
        raise ScenarioError(f"{name}.effort_limit = {arm.effort_limit!r}: must be null for an arm "
                            f"whose model file gives its effort limits ({where}; change the "
                            "file's to change them)")


def chain_from_model(model, *, elbow=1.0, radius=0.0, side=1.0, model_file=None) -> PlanarChain:
    """The PlanarChain of an arm of the user's model file (an ArmModel of
    2 or 3 revolute joints about +-z, config.ArmConfig.directives), read
    at q = 0: b the first joint's axis, L_k the distances between
    successive joint axes and the fingertip, phi_0 + o_k the directions
    between them, s_k each axis's sign along z, the joints' position and
    velocity limits, names and actuators' effort limits (Drake's inf where
    the file gives none). A joint of another type, an axis off z, or a
    link of no length is refused (ScenarioError, one line); arm_kinematics
    then checks the chain against the model at its probe configurations."""
    name, plant = model.name, model.plant
    if model.num_joints not in (2, 3):
        raise ScenarioError(f"{name}.directives: the arm must have 2 or 3 joints (its model "
                            f"has {model.num_joints})")
    joints = sorted((plant.get_joint(j) for j in plant.GetJointIndices(model.instance)
                     if plant.get_joint(j).num_positions() > 0), key=lambda j: j.position_start())
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, model.instance, np.zeros(model.num_joints))
    points, signs = [], []
    for j in joints:
        if not isinstance(j, RevoluteJoint):
            raise ScenarioError(f"{name}.directives: joint '{j.name()}' is a {j.type_name()} "
                                "joint: the arm's joints must be revolute")
        X_WJ = j.frame_on_child().CalcPoseInWorld(context)
        axis = X_WJ.rotation().matrix() @ j.revolute_axis()
        if abs(abs(axis[2]) - 1.0) > 1e-9:
            raise ScenarioError(f"{name}.directives: joint '{j.name()}' turns about "
                                f"{np.round(axis, 6).tolist()} in the world: the arm's joints "
                                "must turn about z, to move the fingertip in the x-y plane")
        points.append(X_WJ.translation()[:2])
        signs.append(float(np.sign(axis[2])))
    if plant.num_actuated_dofs(model.instance) != model.num_joints:
        raise ScenarioError(f"{name}.directives: every joint must have an actuator (the "
                            f"model has {plant.num_actuated_dofs(model.instance)} for "
                            f"{model.num_joints} joints; a URDF gives one by a <transmission>)")
    points.append(model.fingertip(np.zeros(model.num_joints)))
    lengths, angles = [], []
    for k in range(model.num_joints):
        d = points[k + 1] - points[k]
        lengths.append(float(math.hypot(d[0], d[1])))
        if lengths[-1] < 1e-6:
            raise ScenarioError(f"{name}.directives: joint {k + 1}'s axis and the next "
                                f"{'joint' if k + 1 < model.num_joints else 'fingertip'} "
                                "coincide in the x-y plane (a link of no length)")
        angles.append(float(math.atan2(d[1], d[0])))
    lower = plant.GetPositionLowerLimits()[[j.position_start() for j in joints]]
    upper = plant.GetPositionUpperLimits()[[j.position_start() for j in joints]]
    efforts = {plant.get_joint_actuator(k).joint().index(): plant.get_joint_actuator(k)
               .effort_limit() for k in plant.GetJointActuatorIndices(model.instance)}
    return PlanarChain(base=(float(points[0][0]), float(points[0][1])), angle=angles[0],
                       lengths=tuple(lengths), elbow=elbow, radius=radius, side=side,
                       offsets=tuple(_wrap(a - angles[0]) for a in angles),
                       signs=tuple(signs),
                       limits=tuple((float(lo), float(hi)) for lo, hi in zip(lower, upper)),
                       velocity_limits=tuple((float(j.velocity_lower_limits()[0]),
                                              float(j.velocity_upper_limits()[0]))
                                             for j in joints),
                       effort_limits=tuple(float(efforts[j.index()]) for j in joints),
                       joint_names=tuple(j.name() for j in joints), model_file=model_file)
