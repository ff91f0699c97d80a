"""From decoded cell messages to Rerun entities, on the timelines ``tick`` and ``sim_time``.

Entity paths (stable: tests and users rely on them):

- ``world/<arm>/panda_link<i>``: each link's mesh, placed by forward kinematics from the
  published joint positions; ``world/<arm>/panda_link8/peg`` and ``.../hole`` the workpieces;
  ``world/<arm>/panda_link8/wrench`` the measured external force;
- ``world/<arm>/coc``: the frame of the centre of compliance; ``world/<arm>/coc/axes`` the
  parameters' direction of motion (green) and compliant translation (red) and rotation (blue)
  axes;
- ``plots/<arm>/q``, ``plots/<arm>/tau/commanded``, ``plots/<arm>/tau/applied``,
  ``plots/<arm>/wrench``, ``plots/<arm>/pose_error``; ``plots/truth/{depth_mm,
  misalignment_deg, contact_force_n}``;
- ``events`` (sim events) and ``params/<arm>`` (updates and acknowledgements) as text logs;
- ``phase`` (text) and ``plots/phase`` (1 while a reset by motion drives the arms, 0 in an
  episode): each episode's phase from its ``started`` event. A reset by motion is an episode of
  its own (``tick`` restarts at 0 at each), so on ``sim_time``, which runs on through it, the
  reset's motion and the episode it prepares lie one after the other.

Per-entity rate limits keep a long run's memory bounded: time series every ``every`` ticks,
the 3-D scene every ``every_3d`` ticks (by tick number, so what is logged is deterministic).
Per-tick rows are buffered and sent as columns (``send_columns``), ``flush_rows`` at a time: one
``rr.log`` costs 60-100 us of Python, a column of 50 rows about as much as one row.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import rerun as rr

from ..control.kinematics import ArmKinematics
from ..control.workpieces import (
    ADAPTER,
    BACK_PLATE,
    HOLE_DEPTH,
    HOLE_RADIUS,
    HOLE_WALL,
    PEG_LENGTH,
    PEG_RADIUS,
    TOOLTIP_OFFSETS,
)
from ..protocol.errors import UserError
from ..protocol.messages import (
    ARMS,
    ArmState,
    CellTruth,
    ControllerStatus,
    Event,
    EventKind,
    ImpedanceParams,
    ParamsAck,
)
from ..sim_cell.scene import HOLE_SEGMENTS, PLACEMENTS

__all__ = ["DashboardConfig", "RerunBridge"]

JOINTS = [f"joint {i + 1}" for i in range(7)]
WRENCH = ["fx (N)", "fy (N)", "fz (N)", "tx (N m)", "ty (N m)", "tz (N m)"]
POSE_ERROR = ["x (m)", "y (m)", "z (m)", "rx (rad)", "ry (rad)", "rz (rad)"]
WARN_EVENTS = {EventKind.FAULT, EventKind.EVICTED, EventKind.REJECTED, EventKind.DEADLINE_MISSED,
               EventKind.HELD}
FORCE_SCALE = 0.005  # m of arrow per N


@dataclass(frozen=True)
class DashboardConfig:
    every: int = 10  # ticks between time-series samples (100 Hz at 1 kHz)
    every_3d: int = 30  # ticks between scene updates (~33 Hz); telemetry comes every 10

    def __post_init__(self) -> None:
        if self.every < 1 or self.every_3d < 1:
            raise UserError("dashboard rate limits must be >= 1 tick")


def decimate(verts: np.ndarray, faces: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering: merge vertices within ``cell`` (m) voxels, drop faces that collapse.
    The Panda's meshes (65k vertices an arm) would make every recording tens of MB."""
    keys = np.floor(verts / cell).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((len(first), 3))
    np.add.at(sums, inverse, verts)
    new_verts = sums / np.bincount(inverse)[:, None]
    f = inverse[faces]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    return new_verts.astype(np.float32), f[keep].astype(np.uint32)


MESH_CELL = 0.004  # m: voxel of the decimated link meshes (a few hundred kB an arm)


class _Column:
    """Rows of one entity waiting to be sent: ticks, sim times and values."""

    def __init__(self, kind: str):
        self.kind = kind  # "scalars" or "transform"
        self.ticks: list[int] = []
        self.times: list[float] = []
        self.values: list = []


class RerunBridge:
    """Logs cell messages to one Rerun recording stream."""

    def __init__(self, rec: rr.RecordingStream, config: DashboardConfig | None = None,
                 flush_rows: int = 50):
        self.rec = rec
        self.config = config or DashboardConfig()
        self.flush_rows = flush_rows
        self._columns: dict[str, _Column] = {}
        self._coc_bucket: dict[str, int] = {}
        self.kin = {arm: ArmKinematics(TOOLTIP_OFFSETS[arm], meshes=True) for arm in ARMS}
        self.last_q: dict[str, np.ndarray] = {}
        self.logged_states = {arm: 0 for arm in ARMS}
        self._log_static()

    # --- helpers -------------------------------------------------------------------------
    def _row(self, entity: str, kind: str, tick: int, stamp_ns: int, value) -> None:
        col = self._columns.get(entity)
        if col is None:
            col = self._columns[entity] = _Column(kind)
        col.ticks.append(tick)
        col.times.append(stamp_ns / 1e9)
        col.values.append(value)
        if len(col.ticks) >= self.flush_rows:
            self._send(entity, col)

    def _send(self, entity: str, col: _Column) -> None:
        if not col.ticks:
            return
        indexes = [rr.TimeColumn("tick", sequence=col.ticks),
                   rr.TimeColumn("sim_time", duration=col.times)]
        if col.kind == "scalars":
            columns = rr.Scalars.columns(scalars=np.asarray(col.values, dtype=float))
        else:
            pos = np.asarray([v[0] for v in col.values], dtype=float)
            wxyz = np.asarray([v[1] for v in col.values], dtype=float)
            columns = rr.Transform3D.columns(translation=pos, quaternion=wxyz[:, [1, 2, 3, 0]])
        self.rec.send_columns(entity, indexes=indexes, columns=columns)
        col.ticks, col.times, col.values = [], [], []

    def flush(self) -> None:
        """Send every buffered row."""
        for entity, col in self._columns.items():
            self._send(entity, col)

    def _time(self, tick: int, stamp_ns: int) -> None:
        self.rec.set_time("tick", sequence=tick)
        self.rec.set_time("sim_time", duration=stamp_ns / 1e9)

    def _log_static(self) -> None:
        rec = self.rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        meshes = self._link_meshes()
        for arm in ARMS:
            (x, y, z), yaw = PLACEMENTS[arm]
            rec.log(f"world/{arm}", rr.Transform3D(
                translation=[x, y, z], rotation=rr.RotationAxisAngle(axis=[0, 0, 1], radians=yaw)),
                static=True)
            for body, (verts, faces) in meshes.items():
                rec.log(f"world/{arm}/{body}/mesh", rr.Mesh3D(
                    vertex_positions=verts, triangle_indices=faces,
                    albedo_factor=[0.85, 0.85, 0.85, 1.0]), static=True)
            for name in ("q", "tau/commanded", "tau/applied"):
                rec.log(f"plots/{arm}/{name}", rr.SeriesLines(names=JOINTS), static=True)
            rec.log(f"plots/{arm}/wrench", rr.SeriesLines(names=WRENCH), static=True)
            rec.log(f"plots/{arm}/pose_error", rr.SeriesLines(names=POSE_ERROR), static=True)
        rec.log("world/master/panda_link8/peg", rr.Cylinders3D(
            lengths=[PEG_LENGTH], radii=[PEG_RADIUS], centers=[[0, 0, ADAPTER + PEG_LENGTH / 2]],
            colors=[[240, 140, 40]], fill_mode="solid"), static=True)
        angles = 2 * np.pi * np.arange(HOLE_SEGMENTS) / HOLE_SEGMENTS
        r = HOLE_RADIUS + HOLE_WALL / 2
        z = ADAPTER + BACK_PLATE + HOLE_DEPTH / 2
        half_w = HOLE_RADIUS * np.tan(np.pi / HOLE_SEGMENTS)
        rec.log("world/slave/panda_link8/hole", rr.Boxes3D(
            centers=[[r * np.cos(a), r * np.sin(a), z] for a in angles],
            half_sizes=[[HOLE_WALL / 2, half_w, HOLE_DEPTH / 2]] * HOLE_SEGMENTS,
            rotation_axis_angles=[rr.RotationAxisAngle(axis=[0, 0, 1], radians=a)
                                  for a in angles],
            colors=[[90, 130, 190]], fill_mode="solid"), static=True)
        for name in ("depth_mm", "misalignment_deg", "contact_force_n"):
            rec.log(f"plots/truth/{name}", rr.SeriesLines(names=[name]), static=True)
        rec.log("plots/phase", rr.SeriesPoints(names=["reset by motion (1) / episode (0)"]),
                static=True)

    def _link_meshes(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Each link body's mesh in its body frame, decimated."""
        m = self.kin["master"].model
        out = {}
        for g in range(m.ngeom):
            mid = m.geom_dataid[g]
            if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH or mid < 0:
                continue
            v0, nv = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
            f0, nf = m.mesh_faceadr[mid], m.mesh_facenum[mid]
            verts = m.mesh_vert[v0:v0 + nv].astype(float)
            r = np.empty(9)
            mujoco.mju_quat2Mat(r, m.geom_quat[g])
            verts = verts @ r.reshape(3, 3).T + m.geom_pos[g]  # mesh frame -> body frame
            out[m.body(m.geom_bodyid[g]).name] = decimate(verts, m.mesh_face[f0:f0 + nf],
                                                           MESH_CELL)
        return out

    # --- messages ------------------------------------------------------------------------
    def on_state(self, msg: ArmState) -> None:
        arm, c = msg.arm, self.config
        if msg.tick % c.every and msg.tick % c.every_3d:
            return
        self.last_q[arm] = np.asarray(msg.q)
        t, ns = msg.tick, msg.stamp_ns
        if t % c.every == 0:
            self.logged_states[arm] += 1
            self._row(f"plots/{arm}/q", "scalars", t, ns, msg.q)
            self._row(f"plots/{arm}/tau/applied", "scalars", t, ns, msg.tau_applied)
            self._row(f"plots/{arm}/tau/commanded", "scalars", t, ns, msg.tau_commanded)
            self._row(f"plots/{arm}/wrench", "scalars", t, ns, msg.wrench_ext)
        if t % c.every_3d == 0:
            kin = self.kin[arm]
            kin.update(self.last_q[arm])
            for name, pos, quat in kin.link_poses():
                self._row(f"world/{arm}/{name}", "transform", t, ns, (pos, quat))
        if t % (3 * c.every_3d) == 0:  # the force arrow at a third of the scene's rate
            self._time(t, ns)
            self.rec.log(f"world/{arm}/panda_link8/wrench", rr.Arrows3D(
                vectors=[np.asarray(msg.wrench_ext[:3]) * FORCE_SCALE], colors=[[220, 40, 40]]))

    def on_status(self, msg: ControllerStatus) -> None:
        c = self.config
        if msg.tick % c.every == 0:
            self._row(f"plots/{msg.arm}/pose_error", "scalars", msg.tick, msg.stamp_ns,
                      msg.pose_error)
        bucket = msg.tick // c.every_3d  # the first status in each scene period (status may
        if bucket != self._coc_bucket.get(msg.arm) and msg.arm in self.last_q:  # be sparse)
            self._coc_bucket[msg.arm] = bucket
            kin = self.kin[msg.arm]
            kin.update(self.last_q[msg.arm])
            pos, rot = kin.pose(msg.coc if msg.coc in kin.FRAMES else "wrist")
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, rot.ravel())
            self._row(f"world/{msg.arm}/coc", "transform", msg.tick, msg.stamp_ns, (pos, quat))

    def on_params(self, msg: ImpedanceParams) -> None:
        self._time(msg.tick, msg.stamp_ns)
        vectors, colors = [np.asarray(msg.direction) * 0.05], [[40, 200, 40]]
        for k, color in ((msg.k_f, [220, 40, 40]), (msg.k_theta, [40, 80, 230])):
            w, v = np.linalg.eigh(np.asarray(k))
            for i in np.flatnonzero(w < 1e-9):
                vectors.append(v[:, i] * 0.04)
                colors.append(color)
        self.rec.log(f"world/{msg.arm}/coc/axes", rr.Arrows3D(vectors=vectors, colors=colors))
        self.rec.log(f"params/{msg.arm}", rr.TextLog(
            f"params v{msg.version} from {msg.sender}: coc={msg.coc} speed={msg.speed} "
            f"direction={msg.direction} at episode {msg.apply_episode} tick {msg.apply_tick}",
            level=rr.TextLogLevel.INFO))

    def on_ack(self, msg: ParamsAck) -> None:
        self._time(msg.tick, msg.stamp_ns)
        if msg.scheduled:
            text = f"v{msg.version} scheduled"
        elif msg.accepted:
            text = f"v{msg.version} applied at tick {msg.applied_tick}"
        else:
            text = f"v{msg.version} refused: {msg.reason}"
        level = rr.TextLogLevel.INFO if msg.accepted else rr.TextLogLevel.WARN
        self.rec.log(f"params/{msg.arm}", rr.TextLog(text, level=level))

    def on_event(self, msg: Event) -> None:
        self._time(msg.tick, msg.stamp_ns)
        if msg.kind == EventKind.STARTED:
            phase = msg.detail.get("phase", "episode")
            self.rec.log("phase", rr.TextLog(
                f"[episode {msg.episode}] {'reset by motion' if phase == 'reset' else phase}"))
            self.rec.log("plots/phase", rr.Scalars([1.0 if phase == "reset" else 0.0]))
        warn = msg.kind in WARN_EVENTS or msg.detail.get("outcome") not in (None, "success")
        detail = {k: v for k, v in msg.detail.items() if k not in ("qpos", "qvel")}
        self.rec.log("events", rr.TextLog(
            f"[episode {msg.episode}] {msg.kind}: {detail}",
            level=rr.TextLogLevel.WARN if warn else rr.TextLogLevel.INFO))

    def on_truth(self, msg: CellTruth) -> None:
        t, ns = msg.tick, msg.stamp_ns
        self._row("plots/truth/depth_mm", "scalars", t, ns, [msg.depth * 1e3])
        self._row("plots/truth/misalignment_deg", "scalars", t, ns, [msg.misalignment_deg])
        self._row("plots/truth/contact_force_n", "scalars", t, ns, [msg.contact_force])

