# SPDX-License-Identifier: Apache-2.0
"""Swarm navigation metrics computed from recorded trajectories (pure numpy, no simulator needed).

An :class:`EpisodeRecord` holds what an evaluation rollout saw at every recorded frame; every metric is a function of
it, so the metrics are testable on scripted trajectories. :class:`EpisodeMetrics` gathers the same metrics frame by
frame during a rollout (the evaluation does that, so a long episode's snapshot need not carry its trajectories).
Definitions (all in the environment frame, xy plane):

- **Success / turnover / timeout** (paper Fig. 3): a robot succeeds at the first frame it is inside its goal region;
  it turns over at the first frame its roll or pitch exceeds :data:`TURNOVER_ANGLE` *before* it succeeded; it times
  out when neither happened by the last frame. Robots are not reset after success: they stop being counted.
- **Participation**: a robot takes part in the proximity metrics (distances, collisions, passes) from the start up to
  the frame before it succeeds; a turned-over robot keeps taking part (it is still a physical obstacle). The mean
  speed is taken over robots that have neither succeeded nor turned over.
- **Distances**: robot–robot distance is centre to centre; robot–obstacle distance is from the robot centre to the
  obstacle surface (negative inside). The paper's safety lines are :data:`ROBOT_SAFETY_DISTANCE` and
  :data:`OBSTACLE_SAFETY_DISTANCE` on these quantities.
- **Collisions**: robots are discs of radius ``robot_radius``; a robot–robot pair is in contact while the gap
  ``|p_i - p_j| - 2 r < 0``, a robot–obstacle pair while ``distance - r < 0``. One event is counted per rising edge
  of a pair's contact flag (a contact already present at the first frame counts once).
- **Head-on passes**: an *encounter* of two participating robots of one environment is a maximal run of consecutive
  frames with centre distance below :data:`PASS_RADIUS`. It is a *head-on pass* when, at its frame of closest
  approach, both robots move faster than :data:`PASS_MIN_SPEED` with velocity directions within 180 ± 45 deg of each
  other (``cos(angle) < -cos(45 deg)``), and the closest approach is not the encounter's last recorded frame (they
  have started to separate). The pass is *to the right* (right-hand traffic) when each robot has the other on its
  left at closest approach: ``cross(v_i, p_j - p_i) > 0`` and ``cross(v_j, p_i - p_j) > 0``; *to the left* when
  both crosses are negative; otherwise *mixed*. ``right_pass_share = right / passes``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

TURNOVER_ANGLE = 0.5
"""Roll or pitch beyond this [rad] is a turnover (the paper's definition; same as :mod:`warpswarm.world`)."""

ROBOT_RADIUS = 0.3
"""Disc radius [m] of a robot for the collision metrics."""

ROBOT_SAFETY_DISTANCE = 1.0
"""Safety line [m] on the centre-to-centre robot distance (paper Fig. 5)."""

OBSTACLE_SAFETY_DISTANCE = 0.4
"""Safety line [m] on the robot-centre-to-obstacle-surface distance (paper Fig. 5)."""

PASS_RADIUS = 2.0
"""Two robots closer than this [m] are in an encounter (head-on pass candidate)."""

PASS_MIN_SPEED = 0.1
"""Both robots must move faster than this [m/s] at closest approach for a head-on pass."""

PASS_OPPOSING_COS = -math.cos(math.radians(45.0))
"""Velocity directions count as opposing when the cosine of their angle is below this (180 ± 45 deg)."""

OUTCOMES = ("success", "timeout", "turnover")


@dataclass
class EpisodeRecord:
    """Per-frame trajectories of one evaluation episode (T frames, n robots).

    Attributes:
        t: [T] time since the episode start [s].
        pos: [T, n, 2] base positions in the environment frame [m].
        rpy: [T, n, 3] roll, pitch, yaw [rad].
        vel: [T, n, 2] world-frame horizontal base velocity [m/s].
        in_goal: [T, n] bool, the robot is inside its goal region.
        robot_env: [n] environment of each robot.
        cylinders: per environment, [C, 3] vertical cylinders (cx, cy, r) [m].
        boxes: per environment, [B, 5] boxes (cx, cy, yaw, half_x, half_y) [m, rad].
        robot_radius: disc radius of a robot [m].
        horizon: episode length [s] (timeouts are decided at the last frame; informational).
    """

    t: np.ndarray
    pos: np.ndarray
    rpy: np.ndarray
    vel: np.ndarray
    in_goal: np.ndarray
    robot_env: np.ndarray
    cylinders: list = field(default_factory=list)
    boxes: list = field(default_factory=list)
    robot_radius: float = ROBOT_RADIUS
    horizon: float | None = None

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=np.float64)
        self.pos = np.asarray(self.pos, dtype=np.float64)
        self.rpy = np.asarray(self.rpy, dtype=np.float64)
        self.vel = np.asarray(self.vel, dtype=np.float64)
        self.in_goal = np.asarray(self.in_goal, dtype=bool)
        self.robot_env = np.asarray(self.robot_env, dtype=np.int64)
        n_envs = int(self.robot_env.max()) + 1 if self.robot_env.size else 0
        self.cylinders = [np.asarray(c, dtype=np.float64).reshape(-1, 3) for c in self.cylinders] or \
            [np.zeros((0, 3))] * n_envs
        self.boxes = [np.asarray(b, dtype=np.float64).reshape(-1, 5) for b in self.boxes] or \
            [np.zeros((0, 5))] * n_envs
        T, n = self.in_goal.shape
        for name, shape in (("t", (T,)), ("pos", (T, n, 2)), ("rpy", (T, n, 3)), ("vel", (T, n, 2)),
                            ("robot_env", (n,))):
            if getattr(self, name).shape != shape:
                raise ValueError(f"EpisodeRecord.{name} has shape {getattr(self, name).shape}, expected {shape}")
        if len(self.cylinders) < n_envs or len(self.boxes) < n_envs:
            raise ValueError(f"need obstacles for {n_envs} environments, got {len(self.cylinders)} cylinder and "
                             f"{len(self.boxes)} box lists")

    @property
    def n_frames(self) -> int:
        return int(self.t.shape[0])

    @property
    def n_robots(self) -> int:
        return int(self.in_goal.shape[1])

    def env_subset(self, env: int) -> EpisodeRecord:
        """The record of one environment's robots (that environment renumbered 0)."""
        sel = np.flatnonzero(self.robot_env == env)
        return EpisodeRecord(t=self.t, pos=self.pos[:, sel], rpy=self.rpy[:, sel], vel=self.vel[:, sel],
                             in_goal=self.in_goal[:, sel], robot_env=np.zeros(sel.size, dtype=np.int64),
                             cylinders=[self.cylinders[env]], boxes=[self.boxes[env]],
                             robot_radius=self.robot_radius, horizon=self.horizon)


# ---------------------------------------------------------------------------------------------------- geometry
def obstacle_distance(xy: np.ndarray, cylinders: np.ndarray, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance from points to vertical cylinders and yawed boxes in the xy plane, with its gradient.

    Args:
        xy: [m, 2] points [m].
        cylinders: [C, 3] (cx, cy, r) [m].
        boxes: [B, 5] (cx, cy, yaw, half_x, half_y) [m, rad].

    Returns:
        (distance [m, C + B] (negative inside), outward unit gradient [m, C + B, 2]); cylinders first.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    cyl = np.asarray(cylinders, dtype=np.float64).reshape(-1, 3)
    box = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    d_c = xy[:, None, :] - cyl[None, :, :2]
    r_c = np.linalg.norm(d_c, axis=-1)
    dist_c = r_c - cyl[None, :, 2]
    grad_c = np.where(r_c[..., None] > 1e-9, d_c / np.maximum(r_c, 1e-9)[..., None], np.array([1.0, 0.0]))

    cos, sin = np.cos(box[:, 2]), np.sin(box[:, 2])
    rel = xy[:, None, :] - box[None, :, :2]
    local = np.stack([cos * rel[..., 0] + sin * rel[..., 1], -sin * rel[..., 0] + cos * rel[..., 1]], axis=-1)
    q = np.abs(local) - box[None, :, 3:5]
    outside = np.maximum(q, 0.0)
    out_len = np.linalg.norm(outside, axis=-1)
    inside = np.minimum(np.max(q, axis=-1), 0.0)
    dist_b = out_len + inside
    sign = np.where(local >= 0.0, 1.0, -1.0)
    g_out = outside / np.maximum(out_len, 1e-12)[..., None]
    axis = np.argmax(q, axis=-1)
    g_in = np.stack([axis == 0, axis == 1], axis=-1).astype(np.float64)
    g_local = np.where((out_len > 0.0)[..., None], g_out, g_in) * sign
    grad_b = np.stack([cos * g_local[..., 0] - sin * g_local[..., 1], sin * g_local[..., 0] + cos * g_local[..., 1]],
                      axis=-1)
    return np.concatenate([dist_c, dist_b], axis=1), np.concatenate([grad_c, grad_b], axis=1)


# ---------------------------------------------------------------------------------------------------- outcomes
def _first_true(mask: np.ndarray) -> np.ndarray:
    """[n] first frame index where ``mask[:, i]`` holds, ``T`` (never) otherwise."""
    T = mask.shape[0]
    return np.where(mask.any(axis=0), np.argmax(mask, axis=0), T)


def event_frames(record: EpisodeRecord) -> tuple[np.ndarray, np.ndarray]:
    """Frame of success and of turnover per robot (``T`` where it never happened).

    Returns:
        (success_frame [n], turnover_frame [n]); a robot turned over before its first in-goal frame has
        ``success_frame = T``, a robot that succeeded first has ``turnover_frame = T``.
    """
    T = record.n_frames
    tilted = (np.abs(record.rpy[..., 0]) > TURNOVER_ANGLE) | (np.abs(record.rpy[..., 1]) > TURNOVER_ANGLE)
    goal = _first_true(record.in_goal)
    over = _first_true(tilted)
    success = np.where(goal < over, goal, T)
    turnover = np.where(over <= goal, over, T)
    turnover = np.where(success < T, T, turnover)
    return success, turnover


def outcomes(record: EpisodeRecord) -> np.ndarray:
    """[n] final outcome per robot: ``"success"``, ``"turnover"`` or ``"timeout"`` (see module doc)."""
    return _outcomes(*event_frames(record), record.n_frames)


def _outcomes(success: np.ndarray, turnover: np.ndarray, T: int) -> np.ndarray:
    return np.where(success < T, "success", np.where(turnover < T, "turnover", "timeout"))


def outcome_counts(record: EpisodeRecord) -> dict[str, int]:
    """Number of robots per outcome."""
    return _outcome_counts(*event_frames(record), record.n_frames)


def _outcome_counts(success: np.ndarray, turnover: np.ndarray, T: int) -> dict[str, int]:
    won, over = success < T, (success >= T) & (turnover < T)
    return {"success": int(won.sum()), "timeout": int((~won & ~over).sum()), "turnover": int(over.sum())}


def progress_curve(record: EpisodeRecord) -> tuple[np.ndarray, np.ndarray]:
    """Task progress rate over time: (t [T], share [T] of all robots that have succeeded by each frame)."""
    return record.t, _progress_share(event_frames(record)[0], record.n_frames)


def _progress_share(success: np.ndarray, T: int) -> np.ndarray:
    frames = np.arange(T)
    return (success[None, :] <= frames[:, None]).mean(axis=1) if success.size else np.zeros(T)


def time_to_fraction(record: EpisodeRecord, fraction: float) -> float | None:
    """Time [s] at which at least ``fraction`` of the robots have succeeded, ``None`` if never."""
    return _time_to_fraction(record.t, _progress_share(event_frames(record)[0], record.n_frames), fraction)


def _time_to_fraction(t: np.ndarray, share: np.ndarray, fraction: float) -> float | None:
    hit = np.flatnonzero(share >= fraction - 1e-12)
    return float(t[hit[0]]) if hit.size else None


def crossing_rate_p10_p90(times: np.ndarray) -> float | None:
    """Crossings per second between the 10th and the 90th percentile of the crossing ``times`` [s] (NaN: never
    crossed, ignored): 80 % of the crossings over that span; ``None`` for fewer than 5 crossings or a zero span.
    The steady rate at which robots pass a line (an exit), without the first and the last stragglers."""
    t = np.sort(np.asarray(times, dtype=float)[np.isfinite(times)])
    if len(t) < 5:
        return None
    lo, hi = np.percentile(t, [10, 90])
    return float(0.8 * len(t) / (hi - lo)) if hi > lo else None


def participating(record: EpisodeRecord) -> np.ndarray:
    """[T, n] bool: the robot takes part in the proximity metrics (it has not succeeded yet)."""
    success, _ = event_frames(record)
    return np.arange(record.n_frames)[:, None] < success[None, :]


def mean_speed(record: EpisodeRecord) -> float | None:
    """Realised mean horizontal speed [m/s] over (frame, robot) samples of robots not finished (neither
    succeeded nor turned over); ``None`` when there is none."""
    success, turnover = event_frames(record)
    active = np.arange(record.n_frames)[:, None] < np.minimum(success, turnover)[None, :]
    if not active.any():
        return None
    return float(np.linalg.norm(record.vel, axis=-1)[active].mean())


# ---------------------------------------------------------------------------------------------------- proximity
@dataclass
class ProximityStats:
    """Result of :func:`proximity` (see the module doc for the definitions).

    Attributes:
        min_robot_distance: [T] per frame, the smallest centre-to-centre distance of two participating robots of one
            environment [m] (NaN when no environment has two).
        min_obstacle_distance: [T] per frame, the smallest robot-centre-to-obstacle-surface distance of a
            participating robot [m] (NaN when none or no obstacle).
        robot_collisions: robot–robot contact events.
        obstacle_collisions: robot–obstacle contact events.
        passes: head-on passes.
        right_passes: head-on passes resolved to the right.
        left_passes: head-on passes resolved to the left.
    """

    min_robot_distance: np.ndarray
    min_obstacle_distance: np.ndarray
    robot_collisions: int
    obstacle_collisions: int
    passes: int
    right_passes: int
    left_passes: int

    @property
    def right_pass_share(self) -> float | None:
        return self.right_passes / self.passes if self.passes else None


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


class ProximityScan:
    """The proximity metrics one frame at a time: :func:`proximity` is a scan over a record's frames, and
    :class:`EpisodeMetrics` runs the same scan during a rollout, so a long episode's snapshot needs this state (contact
    flags, open encounters) instead of its trajectories.

    Args:
        robot_env: [n] environment of each robot.
        cylinders, boxes: per environment, as in :class:`EpisodeRecord`.
        robot_radius: disc radius of a robot [m].
    """

    def __init__(self, robot_env: np.ndarray, cylinders: list, boxes: list, robot_radius: float = ROBOT_RADIUS):
        self.robot_env = np.asarray(robot_env, dtype=np.int64)
        n = self.n = self.robot_env.size
        self.cylinders, self.boxes, self.r = cylinders, boxes, float(robot_radius)
        self.upper = np.triu(np.ones((n, n), dtype=bool), k=1) & (self.robot_env[:, None] == self.robot_env[None, :])
        self.n_obs = [len(c) + len(b) for c, b in zip(cylinders, boxes, strict=False)]
        self.max_obs = max(self.n_obs, default=0)
        self.frames = 0
        self.min_rr: list[float] = []
        self.min_ro: list[float] = []
        self.rr_prev = np.zeros((n, n), dtype=bool)
        self.ro_prev = np.zeros((n, self.max_obs), dtype=bool)
        self.rr_events = self.ro_events = 0
        # open encounters: per pair the closest distance so far and, at that frame, both velocities and p_j - p_i
        self.open = np.zeros((n, n), dtype=bool)
        self.best_d = np.full((n, n), np.inf)
        self.best_frame = np.zeros((n, n), dtype=np.int64)
        self.best_vi = np.zeros((n, n, 2))
        self.best_vj = np.zeros((n, n, 2))
        self.best_dp = np.zeros((n, n, 2))
        self.passes = self.right = self.left = 0

    def _close(self, pairs: np.ndarray, last_frame: int) -> None:
        i, j = np.nonzero(pairs)
        keep = self.best_frame[i, j] < last_frame  # closest approach strictly before the last frame: they separated
        i, j = i[keep], j[keep]
        vi, vj, d = self.best_vi[i, j], self.best_vj[i, j], self.best_dp[i, j]
        si, sj = np.linalg.norm(vi, axis=-1), np.linalg.norm(vj, axis=-1)
        cos = np.sum(vi * vj, axis=-1) / np.maximum(si * sj, 1e-12)
        head_on = (si > PASS_MIN_SPEED) & (sj > PASS_MIN_SPEED) & (cos < PASS_OPPOSING_COS)
        ci, cj = _cross(vi, d), _cross(vj, -d)
        self.passes += int(head_on.sum())
        self.right += int((head_on & (ci > 0) & (cj > 0)).sum())
        self.left += int((head_on & (ci < 0) & (cj < 0)).sum())

    def add(self, pos: np.ndarray, vel: np.ndarray, part: np.ndarray) -> None:
        """Scan one frame: ``pos`` [n, 2] and ``vel`` [n, 2] of every robot, ``part`` [n] bool: it takes part."""
        k, r = self.frames, self.r
        p = np.asarray(pos, dtype=np.float64)
        v = np.asarray(vel, dtype=np.float64)
        both = self.upper & part[:, None] & part[None, :]
        dp = p[None, :, :] - p[:, None, :]  # [i, j] = p_j - p_i
        dist = np.linalg.norm(-dp, axis=-1)
        self.min_rr.append(float(dist[both].min()) if both.any() else math.nan)
        contact = both & (dist < 2.0 * r)
        self.rr_events += int((contact & ~self.rr_prev).sum())
        self.rr_prev = contact

        near = both & (dist < PASS_RADIUS)
        ended = self.open & ~near
        if ended.any():
            self._close(ended, k - 1)
        starts = near & ~self.open
        self.best_d[starts] = np.inf
        closer = near & (dist < self.best_d)
        self.best_d[closer] = dist[closer]
        self.best_frame[closer] = k
        ci, cj = np.nonzero(closer)
        self.best_vi[ci, cj], self.best_vj[ci, cj], self.best_dp[ci, cj] = v[ci], v[cj], dp[ci, cj]
        self.open = near

        min_ro = math.nan
        if self.max_obs:
            ro_dist = np.full((self.n, self.max_obs), np.inf)
            for e, (cyl, box) in enumerate(zip(self.cylinders, self.boxes, strict=False)):
                sel = np.flatnonzero(self.robot_env == e)
                if sel.size and self.n_obs[e]:
                    ro_dist[sel, :self.n_obs[e]] = obstacle_distance(p[sel], cyl, box)[0]
            ro_dist[~part] = np.inf
            if np.isfinite(ro_dist).any():
                min_ro = float(ro_dist.min())
            contact_o = ro_dist < r
            self.ro_events += int((contact_o & ~self.ro_prev).sum())
            self.ro_prev = contact_o
        self.min_ro.append(min_ro)
        self.frames += 1

    def stats(self) -> ProximityStats:
        """The metrics of the frames scanned so far (encounters still open are closed at the last frame)."""
        passes, right, left = self.passes, self.right, self.left
        if self.open.any():
            self._close(self.open, self.frames - 1)
        out = ProximityStats(min_robot_distance=np.asarray(self.min_rr, dtype=np.float64),
                             min_obstacle_distance=np.asarray(self.min_ro, dtype=np.float64),
                             robot_collisions=self.rr_events, obstacle_collisions=self.ro_events,
                             passes=self.passes, right_passes=self.right, left_passes=self.left)
        self.passes, self.right, self.left = passes, right, left  # the scan may go on
        return out

    def state_dict(self) -> dict:
        """The scan's state as numpy arrays and numbers (open encounters only, so it stays small)."""
        i, j = np.nonzero(self.open)
        return {"frames": self.frames, "min_rr": np.asarray(self.min_rr), "min_ro": np.asarray(self.min_ro),
                "rr_prev": np.argwhere(self.rr_prev), "ro_prev": np.argwhere(self.ro_prev),
                "events": np.array([self.rr_events, self.ro_events, self.passes, self.right, self.left]),
                "open": np.stack([i, j], axis=1), "best_d": self.best_d[i, j], "best_frame": self.best_frame[i, j],
                "best_vi": self.best_vi[i, j], "best_vj": self.best_vj[i, j], "best_dp": self.best_dp[i, j]}

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` output into a scan built for the same robots and obstacles."""
        self.frames = int(state["frames"])
        self.min_rr, self.min_ro = [float(x) for x in state["min_rr"]], [float(x) for x in state["min_ro"]]
        self.rr_prev[:] = False
        self.ro_prev[:] = False
        self.rr_prev[tuple(np.asarray(state["rr_prev"]).T)] = True
        self.ro_prev[tuple(np.asarray(state["ro_prev"]).T)] = True
        self.rr_events, self.ro_events, self.passes, self.right, self.left = (int(x) for x in state["events"])
        self.open[:] = False
        ij = tuple(np.asarray(state["open"]).T)
        self.open[ij] = True
        self.best_d[ij], self.best_frame[ij] = state["best_d"], state["best_frame"]
        self.best_vi[ij], self.best_vj[ij], self.best_dp[ij] = state["best_vi"], state["best_vj"], state["best_dp"]


def proximity(record: EpisodeRecord) -> ProximityStats:
    """Distances, collision events and head-on passes in one scan over the frames (O(T n^2) time, O(n^2) memory)."""
    scan = ProximityScan(record.robot_env, record.cylinders, record.boxes, record.robot_radius)
    part = participating(record)
    for k in range(record.n_frames):
        scan.add(record.pos[k], record.vel[k], part[k])
    return scan.stats()


# ---------------------------------------------------------------------------------------------------- summary
def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def summarize(record: EpisodeRecord, proximity_stats: ProximityStats | None = None) -> dict:
    """Every metric of one episode as a JSON-serialisable dict (``None`` for undefined values, never NaN)."""
    prox = proximity_stats if proximity_stats is not None else proximity(record)
    success, turnover = event_frames(record)
    return _summary(record.t, success, turnover, prox, mean_speed(record), record.horizon)


def _summary(t: np.ndarray, success: np.ndarray, turnover: np.ndarray, prox: ProximityStats,
             speed: float | None, horizon: float | None) -> dict:
    T, n = t.shape[0], success.size
    counts = _outcome_counts(success, turnover, T)
    share = _progress_share(success, T)
    rr, ro = prox.min_robot_distance, prox.min_obstacle_distance
    return {
        "robots": n,
        "frames": T,
        "duration_s": float(t[-1]) if T else 0.0,
        "horizon_s": horizon,
        "outcomes": counts,
        "success_rate": counts["success"] / n if n else None,
        "time_to_50_s": _time_to_fraction(t, share, 0.5),
        "time_to_75_s": _time_to_fraction(t, share, 0.75),
        "time_to_100_s": _time_to_fraction(t, share, 1.0),
        "robot_collisions": prox.robot_collisions,
        "obstacle_collisions": prox.obstacle_collisions,
        "min_robot_distance_m": _finite_or_none(np.nanmin(rr)) if np.isfinite(rr).any() else None,
        "min_obstacle_distance_m": _finite_or_none(np.nanmin(ro)) if np.isfinite(ro).any() else None,
        "frames_below_robot_safety": int(np.sum(rr < ROBOT_SAFETY_DISTANCE)),
        "frames_below_obstacle_safety": int(np.sum(ro < OBSTACLE_SAFETY_DISTANCE)),
        "mean_speed_mps": speed,
        "head_on_passes": prox.passes,
        "right_passes": prox.right_passes,
        "left_passes": prox.left_passes,
        "right_pass_share": prox.right_pass_share,
    }


# ---------------------------------------------------------------------------------------------------- streaming
class EpisodeMetrics:
    """Every metric of :func:`summarize` gathered frame by frame during a rollout, without keeping the trajectories.

    Events are decided causally (the frame a robot first tilts past :data:`TURNOVER_ANGLE` is its turnover unless it
    succeeded earlier; the first frame it is in its goal without having tilted is its success), which is what
    :func:`event_frames` finds afterwards, and the proximity metrics run the same :class:`ProximityScan`; so
    :meth:`summary` equals ``summarize`` of the recorded episode (the mean speed up to summation order).
    :meth:`state_dict` is small (no per-frame trajectories): an episode snapshot holds it instead of the frames.

    Args:
        robot_env, cylinders, boxes, robot_radius: as in :class:`EpisodeRecord`.
        dt: seconds per frame (frame ``k`` is at ``(k + 1) dt``, as :func:`warpswarm.evaluate.record_episode`).
        horizon: episode length [s] (informational).
    """

    def __init__(self, robot_env: np.ndarray, cylinders: list, boxes: list, dt: float,
                 robot_radius: float = ROBOT_RADIUS, horizon: float | None = None):
        self.scan = ProximityScan(robot_env, cylinders, boxes, robot_radius)
        n = self.scan.n
        self.dt, self.horizon = float(dt), horizon
        self.success = np.full(n, -1, dtype=np.int64)  # -1: not (yet)
        self.turnover = np.full(n, -1, dtype=np.int64)
        self.speed_sum, self.speed_count = 0.0, 0

    @property
    def frames(self) -> int:
        return self.scan.frames

    def add(self, pos: np.ndarray, rpy: np.ndarray, vel: np.ndarray, in_goal: np.ndarray) -> None:
        """One frame: ``pos`` [n, 2], ``rpy`` [n, 3], ``vel`` [n, 2], ``in_goal`` [n] bool (as in EpisodeRecord)."""
        k = self.frames
        rpy = np.asarray(rpy, dtype=np.float64)
        vel = np.asarray(vel, dtype=np.float64)
        tilted = (np.abs(rpy[:, 0]) > TURNOVER_ANGLE) | (np.abs(rpy[:, 1]) > TURNOVER_ANGLE)
        undecided = (self.success < 0) & (self.turnover < 0)
        self.turnover[undecided & tilted] = k
        self.success[undecided & ~tilted & np.asarray(in_goal, dtype=bool)] = k
        active = (self.success < 0) & (self.turnover < 0)
        if active.any():
            self.speed_sum += float(np.linalg.norm(vel[active], axis=-1).sum())
            self.speed_count += int(active.sum())
        self.scan.add(pos, vel, self.success < 0)

    def event_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """(success_frame [n], turnover_frame [n]) as :func:`event_frames`, ``T`` = frames so far where never."""
        T = self.frames
        return np.where(self.success < 0, T, self.success), np.where(self.turnover < 0, T, self.turnover)

    def outcomes(self) -> np.ndarray:
        """[n] outcome per robot so far, as :func:`outcomes`."""
        return _outcomes(*self.event_frames(), self.frames)

    @property
    def t(self) -> np.ndarray:
        return (np.arange(self.frames) + 1) * self.dt

    def proximity(self) -> ProximityStats:
        return self.scan.stats()

    def progress_curve(self) -> tuple[np.ndarray, np.ndarray]:
        return self.t, _progress_share(self.event_frames()[0], self.frames)

    def summary(self, proximity_stats: ProximityStats | None = None) -> dict:
        """The :func:`summarize` dict of the frames added so far."""
        prox = proximity_stats if proximity_stats is not None else self.proximity()
        speed = self.speed_sum / self.speed_count if self.speed_count else None
        return _summary(self.t, *self.event_frames(), prox, speed, self.horizon)

    def state_dict(self) -> dict:
        return {"scan": self.scan.state_dict(), "success": self.success.copy(), "turnover": self.turnover.copy(),
                "speed": np.array([self.speed_sum]), "speed_count": self.speed_count}

    def load_state_dict(self, state: dict) -> None:
        self.scan.load_state_dict(state["scan"])
        self.success[:] = state["success"]
        self.turnover[:] = state["turnover"]
        self.speed_sum, self.speed_count = float(np.asarray(state["speed"])[0]), int(state["speed_count"])
