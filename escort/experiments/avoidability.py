"""Was a collision avoidable? An escape oracle for runs that touched (issue 12).

A campaign counts every collision against the controller, but a follower at its rated joint
speeds and torque limits cannot outrun everything: an obstacle faster than its link, seen
only when it enters the sensing range, may leave no escape at all. This experiment asks, for
a run that touched, whether *any* admissible motion of the follower would have avoided the
contact, knowing the obstacles' and the leader's whole future (which no controller does):

1. the run is replayed up to its first contact (the exact judge's clearance < 0), keeping
   the follower's state and the leader's capsules at every step; the start of the escape is
   the step at which the pair that touched last entered the sensing range (the first moment
   a controller with that sensing could react to it), or ``lead`` seconds before contact;
2. from the follower's state there, an *escape* is searched: joint accelerations, the run's
   own plus a correction piecewise linear over knots every ``knot_s`` seconds (so that the
   search starts from what the controller did), that maximize the smallest exact clearance
   s to every obstacle and leader capsule over the horizon (to ``after`` seconds past the
   contact), subject at every ``dt`` of the horizon to the torque limits
   |M ddq + C dq + G| <= tau_max (the plant's), the rated joint speeds |dq| <= v_max and
   the joint limits; tracking is ignored. SciPy's SLSQP on the epigraph form (maximize s
   subject to clearance_k >= s),
   with finite-difference Jacobians over one rollout per perturbed knot, from two starts
   (the run's own accelerations, and braking to rest);
3. the best escape is replayed at the control rate (1 ms), and its clearance and limit use
   are measured there. The clearance is the judge's (obstacles, leader capsules) and the
   follower's self pairs' (coal), in the search and on the replay.

Verdict: **avoidable** when the replay stays clear (> 0) within the limits (torques and
speeds within 0.1 % of theirs); otherwise **no escape found**. The second is evidence, not
proof: SLSQP is a local method. The first is a proof by example (the replay is the
follower's exact kinematics against the exact judge), and says the controller, not the
physics, lost the scene.

    python -m escort.experiments.avoidability SCENE.toml ... [--lead S] [--after S]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import coal
import numpy as np
import pinocchio as pin
from scipy.optimize import minimize

from escort.errors import EscortError, ScenarioError
from escort.sensing.judge import place_capsule
from escort.sim.loop import Simulation
from escort.sim.scenario import Scenario, load_scenario

__all__ = ["Escape", "EscapeProblem", "Trace", "escape_of", "trace_to_contact"]

#: A torque or speed limit counts as respected within this fraction of it, a joint limit
#: within :data:`ANGLE_TOLERANCE` [rad] (the optimizer stops on its constraints' boundary).
LIMIT_TOLERANCE = 1e-3
ANGLE_TOLERANCE = 1e-6


@dataclass
class Trace:
    """A run up to its first contact: the follower's states ``q``, ``dq`` (S, nq) at every
    step, the leader's capsules (S, Kl, 2, 3) (None without a leader), the contact step
    ``k_hit`` (None: the run never touched), the pair (judge row, judge column) that touched
    and ``k_entry``, the step at which it last entered the sensing range (None: the
    controller does not sense that body)."""

    q: np.ndarray
    dq: np.ndarray
    leader_capsules: np.ndarray | None
    k_hit: int | None
    pair: tuple[int, int] | None
    k_entry: int | None
    min_clearance: float


def trace_to_contact(sim: Simulation) -> Trace:
    """Run ``sim`` to its first contact (or its end), keeping what an escape needs."""
    world = sim.world
    if world is None:
        raise ScenarioError(f"{sim.scenario.path}: no obstacles, so nothing to escape")
    stride = world.n_columns + 1
    qs, dqs, leader = [], [], []
    within: dict[int, int] = {}  # pair key -> the step it (last) entered the sensing range
    k_hit = pair = k_entry = None
    lowest = math.inf
    for k in range(sim.n_steps):
        step = sim.step(k)
        qs.append(sim.q_f.copy())
        dqs.append(sim.dq_f.copy())
        if step.leader is not None:
            leader.append(step.leader.kin.capsules.copy())
        keys = set(step.sensed.contacts.key.tolist()) if step.sensed is not None else set()
        within = {key: within.get(key, k) for key in keys}
        clear = sim.judge(step)
        assert clear is not None
        lowest = min(lowest, float(np.nanmin(clear)))
        if lowest < 0.0:
            row, col = np.unravel_index(int(np.nanargmin(clear)), clear.shape)
            k_hit, pair = k, (int(row), int(col))
            body = _sensed_body(sim, int(row))
            if body is not None:
                k_entry = within.get(body * stride + int(col))
            break
        sim.advance(step)
    return Trace(
        np.array(qs),
        np.array(dqs),
        np.array(leader) if leader else None,
        k_hit,
        pair,
        k_entry,
        lowest,
    )


def _sensed_body(sim: Simulation, judge_row: int) -> int | None:
    """The sensing layer's body row of a judge row (the judge has a row per follower capsule
    and, for end-effector avoidance, the tool sphere last), or None when the controller does
    not sense that body (a capsule under end-effector-only avoidance)."""
    world = sim.world
    assert world is not None
    if world.bodies.whole_robot:
        return judge_row
    return 0 if judge_row == sim.follower.n_capsules else None


@dataclass
class Escape:
    """The oracle's answer for one run (module docstring). Clearances [m]: the run's smallest
    (``run_min_clearance``), the run as the search integrates it up to the contact
    (``start_clearance``, the correction zero: how faithfully the search starts from the
    controller's motion), the
    best escape's in the search and on its replay; ``torque_use`` and ``speed_use`` the
    largest |tau| / tau_max and |dq| / v_max on the replay."""

    scene: str
    touched: bool
    t_hit: float | None = None
    t_start: float | None = None
    run_min_clearance: float | None = None
    start_clearance: float | None = None
    escape_clearance: float | None = None
    replay_clearance: float | None = None
    torque_use: float | None = None
    speed_use: float | None = None
    verdict: str = "did not touch"


class EscapeProblem:
    """The escape from step ``k0`` of ``trace`` over ``horizon`` [s] (module docstring):
    ``knots`` piecewise-linear acceleration knots, constraints every ``dt`` [s]."""

    def __init__(
        self, sim: Simulation, trace: Trace, k0: int, horizon: float, knots: int, dt: float
    ) -> None:
        self.sim = sim
        self.robot = sim.follower
        self.model, self.data = self.robot.model, self.robot.model.createData()
        self.trace, self.k0 = trace, k0
        self.t0 = k0 * sim.dt
        self.horizon, self.dt = float(horizon), float(dt)
        self.nq = self.robot.nq
        self.knot_times = np.linspace(0.0, self.horizon, knots)
        plant = sim.follower_plant
        self.tau_max = plant.torque_limits
        self.friction = plant.friction
        self.v_max = self.robot.velocity_limit
        self.lower, self.upper = self.robot.lower, self.robot.upper
        assert sim.avoidance is not None
        self.judge = sim.avoidance.judge
        self._cache: tuple[bytes, tuple[np.ndarray, ...]] | None = None
        # the follower's self pairs, by coal (the judge measures obstacles and the leader)
        caps = self.robot.capsules(trace.q[k0])
        self._shapes = [
            coal.Capsule(float(r), float(np.linalg.norm(c[1] - c[0])))
            for c, r in zip(caps, self.robot.capsule_radii, strict=True)
        ]
        self._tfs = [coal.Transform3s() for _ in self._shapes]
        self._request, self._result = coal.DistanceRequest(), coal.DistanceResult()
        self._request.enable_signed_distance = True

    def self_clearance(self, capsules: np.ndarray) -> float:
        """The smallest distance [m] between the follower's self-collision pairs with its
        capsules at ``capsules`` (K, 2, 3) (+inf without self pairs)."""
        pairs = self.robot.self_collision_pairs
        if not pairs:
            return math.inf
        for tf, (a, b) in zip(self._tfs, capsules.tolist(), strict=True):
            place_capsule(tf, a, b)
        lowest = math.inf
        shapes, tfs, request, result = self._shapes, self._tfs, self._request, self._result
        for a, b in pairs:
            result.clear()
            d = coal.distance(shapes[a], tfs[a], shapes[b], tfs[b], request, result)
            lowest = min(lowest, float(d))
        return lowest

    def accelerations(self, x: np.ndarray, times: np.ndarray, dt: float) -> np.ndarray:
        """(T, nq) joint accelerations [rad/s^2] over the steps of ``dt`` [s] starting at
        ``times`` [s] from the start: the run's own, averaged over each step
        (:meth:`own_accelerations`), plus the knots' piecewise-linear correction ``x``, so
        that x = 0 is the run itself (up to the integrator)."""
        knots = x.reshape(len(self.knot_times), self.nq)
        correction = np.stack(
            [np.interp(times, self.knot_times, knots[:, j]) for j in range(self.nq)], 1
        )
        return self.own_accelerations(times, dt) + correction

    def own_accelerations(self, times: np.ndarray, dt: float) -> np.ndarray:
        """(T, nq) the run's mean joint accelerations [rad/s^2] over [t, t + dt) for
        ``times`` t [s] from the start: its velocity change over that time over dt (zero
        after the trace, which ends at the contact)."""
        dq = self.trace.dq
        sim_dt = self.sim.dt
        last = len(dq) - 1
        k = np.minimum(self.k0 + np.rint(times / sim_dt).astype(int), last)
        k_end = np.minimum(self.k0 + np.rint((times + dt) / sim_dt).astype(int), last)
        return (dq[k_end] - dq[k]) / dt

    def rollout(self, x: np.ndarray, dt: float | None = None) -> tuple[np.ndarray, ...]:
        """(clearance, torque use, speed use, limit margin) (T,) along the motion of knot
        values ``x``, integrated (semi-implicit Euler) at ``dt`` (default: the problem's);
        the clearance is the judge's and the follower's self pairs' smallest."""
        dt = self.dt if dt is None else dt
        if dt == self.dt and self._cache is not None and self._cache[0] == x.tobytes():
            return self._cache[1]
        steps = round(self.horizon / dt)
        times = dt * np.arange(steps)
        ddq = self.accelerations(x, times, dt)
        q, dq = self.trace.q[self.k0].copy(), self.trace.dq[self.k0].copy()
        clear, torque, speed, margin = (np.empty(steps) for _ in range(4))
        leader = self.trace.leader_capsules
        tool = self.judge.tool_row
        for i in range(steps):
            tau = pin.rnea(self.model, self.data, q, dq, ddq[i])
            if self.friction is not None:
                tau = tau + self.friction * dq
            torque[i] = float(np.max(np.abs(tau) / self.tau_max))
            dq = dq + dt * ddq[i]
            q = q + dt * dq
            speed[i] = float(np.max(np.abs(dq) / self.v_max))
            margin[i] = float(np.min(np.minimum(q - self.lower, self.upper - q)))
            t = self.t0 + times[i] + dt
            k = min(self.k0 + round((times[i] + dt) / self.sim.dt), self.sim.n_steps - 1)
            caps = None if leader is None else leader[min(k, len(leader) - 1)]
            point = self.robot.fk(q)[:3, 3] if tool else None
            mine = self.robot.capsules(q)
            judged = float(np.nanmin(self.judge(t, mine, caps, point)))
            clear[i] = min(judged, self.self_clearance(mine))
        out = (clear, torque, speed, margin)
        if dt == self.dt:
            self._cache = (x.tobytes(), out)
        return out

    def constraints(self, z: np.ndarray) -> np.ndarray:
        """Every inequality (>= 0) of the epigraph form at ``z`` = [x, s]."""
        clear, torque, speed, margin = self.rollout(z[:-1])
        return np.concatenate([clear - z[-1], 1.0 - torque, 1.0 - speed, margin])

    def constraint_jacobian(self, z: np.ndarray, step: float = 1e-2) -> np.ndarray:
        """Forward differences of :meth:`constraints` (one rollout per knot value)."""
        base = self.constraints(z)
        J = np.empty((len(base), len(z)))
        for i in range(len(z) - 1):
            dz = z.copy()
            dz[i] += step
            J[:, i] = (self.constraints(dz) - base) / step
        J[:, -1] = 0.0
        J[: self._n_clear, -1] = -1.0
        return J

    @property
    def _n_clear(self) -> int:
        return round(self.horizon / self.dt)

    def starts(self) -> list[np.ndarray]:
        """Initial corrections: none (the run itself), and braking to rest over the
        horizon instead of the run's accelerations."""
        own = self.own_accelerations(self.knot_times, self.dt)
        brake = -self.trace.dq[self.k0] / max(self.horizon, 1e-9) - own
        return [np.zeros(own.size), brake.ravel()]

    def solve(self, iterations: int = 60) -> tuple[np.ndarray, float]:
        """(best knot values, their rollout clearance) over the starts."""
        best_x, best_s = None, -math.inf
        for x0 in self.starts():
            clear0 = self.rollout(x0)[0]
            z0 = np.append(x0, float(clear0.min()))
            result = minimize(
                lambda z: -z[-1],
                z0,
                jac=lambda z: np.append(np.zeros(len(z) - 1), -1.0),
                constraints=[
                    {"type": "ineq", "fun": self.constraints, "jac": self.constraint_jacobian}
                ],
                method="SLSQP",
                options={"maxiter": iterations, "ftol": 1e-6},
            )
            x = result.x[:-1]
            clear, torque, speed, margin = self.rollout(x)
            admissible = torque.max() <= 1 + LIMIT_TOLERANCE and speed.max() <= 1 + LIMIT_TOLERANCE
            admissible = admissible and margin.min() >= -ANGLE_TOLERANCE
            s = float(clear.min()) if admissible else -math.inf
            if best_x is None or s > best_s:
                best_x, best_s = x, s
        assert best_x is not None
        return best_x, best_s


def escape_of(
    scenario: Scenario,
    name: str,
    *,
    lead: float | None = None,
    after: float = 0.3,
    knot_s: float = 0.05,
    dt: float = 0.005,
    iterations: int = 30,
) -> Escape:
    """The oracle for a loaded ``scenario``, reported as ``name`` (module docstring): the
    escape starts when the touching pair entered the sensing range, or ``lead`` [s] before
    the contact; knots every ``knot_s`` [s], constraints every ``dt`` [s], ``iterations`` of
    SLSQP per start, the horizon ``after`` [s] past the contact."""
    path = name
    sim = Simulation(scenario)
    trace = trace_to_contact(sim)
    if trace.k_hit is None:
        return Escape(path, touched=False, run_min_clearance=trace.min_clearance)
    if lead is not None or trace.k_entry is None:
        k0 = max(0, trace.k_hit - round((0.5 if lead is None else lead) / sim.dt))
    else:
        k0 = trace.k_entry
    fresh = Simulation(scenario)  # its own judge state and workspaces
    horizon = min((trace.k_hit - k0) * sim.dt + after, (sim.n_steps - 1 - k0) * sim.dt)
    knots = max(2, round(horizon / knot_s) + 1)
    problem = EscapeProblem(fresh, trace, k0, horizon, knots, dt)
    until_hit = max(1, round((trace.k_hit - k0) * sim.dt / dt))
    start = float(problem.rollout(np.zeros(problem.nq * knots))[0][:until_hit].min())
    x, s = problem.solve(iterations)
    clear, torque, speed, margin = problem.rollout(x, dt=sim.dt)
    admissible = (
        torque.max() <= 1 + LIMIT_TOLERANCE
        and speed.max() <= 1 + LIMIT_TOLERANCE
        and margin.min() >= -ANGLE_TOLERANCE
    )
    replay = float(clear.min())
    avoidable = admissible and replay > 0.0
    return Escape(
        path,
        touched=True,
        t_hit=trace.k_hit * sim.dt,
        t_start=k0 * sim.dt,
        run_min_clearance=trace.min_clearance,
        start_clearance=start,
        escape_clearance=s,
        replay_clearance=replay,
        torque_use=float(torque.max()),
        speed_use=float(speed.max()),
        verdict="avoidable" if avoidable else "no escape found",
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenes", nargs="+", help="scenario files of runs that touched")
    parser.add_argument("--lead", type=float, default=None, help="start this long before")
    parser.add_argument("--after", type=float, default=0.3, help="horizon past the contact [s]")
    parser.add_argument("--iterations", type=int, default=30, help="SLSQP iterations per start")
    args = parser.parse_args(argv)
    for scene in args.scenes:
        try:
            answer = escape_of(
                load_scenario(scene),
                scene,
                lead=args.lead,
                after=args.after,
                iterations=args.iterations,
            )
        except EscortError as exc:
            print(f"escort: {exc}", file=sys.stderr)
            return 2
        print(json.dumps(asdict(answer)), flush=True)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
