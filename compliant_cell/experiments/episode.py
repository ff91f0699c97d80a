"""One episode of a configuration (the paper's, its analysis's or one's own): reset to the
initial condition, give both controllers their parameters from tick 0, run to the outcome, and
report outcome and metrics.

The same :func:`run_with_client` drives a cell over Zenoh (sim and controllers as processes) or
fused in one process on the in-memory bus; for one seed both give identical results.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pydantic import BaseModel, ConfigDict

from ..control.gains import CELL_GAINS, GAINS, Gains
from ..control.presets import PAPER_AXES, Axes, Configuration, arm_params, find_configuration
from ..dashboard import DashboardService, open_recording
from ..protocol import BusConfig
from ..protocol.errors import UserError
from ..protocol.messages import ARMS
from ..services.direct import DirectCell
from ..services.fused import FusedCell
from ..services.launcher import cell_processes, joined_cell
from ..sim_cell.client import CellClient
from ..sim_cell.core import Truth
from ..sim_cell.scene import JointFriction, SceneOptions
from ..sim_cell.service import SENSING_NOISE, SimConfig
from ..sim_cell.summary import ArmMetrics, ArmPose, EpisodeSummary, ParamsApplied

__all__ = ["EpisodeRequest", "EpisodeMetrics", "FinalPose", "EpisodeResult", "ParamsChanged",
           "run_with_client", "run_request", "run_direct", "result_of", "request_params",
           "print_result", "params_line", "settings", "settings_line", "markdown_table"]

METRIC_KEYS = ("joint_distance", "weighted_joint_distance", "max_joint_distance",
               "peak_contact_force")


def settings(scene: SceneOptions, gains: Gains) -> dict:
    """What the paper does not fix, as run: the named gains (``custom`` when none is), their
    stiff axes and push, and the joint friction (for the tables' headers)."""
    friction = scene.friction
    return {"gains": next((n for n, g in GAINS.items() if g == gains), "custom"),
            "stiffness": [gains.stiff_k_f, gains.stiff_k_theta], "push_n": gains.push,
            "described": gains.describe(),
            "joint_stiction": f"{friction.scale:g}x" if friction.enabled else "off"}


def settings_line(s: dict) -> str:
    """:func:`settings` in one line, as the commands print it under their tables."""
    return (f"settings: --gains {s['gains']} ({s['described']}), "
            f"joint stiction {s['joint_stiction']}")


def markdown_table(head: list[str], rows: list[list[str]]) -> str:
    """A Markdown table of ``rows`` under ``head`` (the written tables of ``cell paper``)."""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows]) + "\n"


@dataclass(frozen=True)
class EpisodeRequest:
    """One episode to run: the configuration (``config``, its name, what results and tables
    are keyed by), the initial orientation error (deg) and the seed of its noise, the task's
    axes, scene, gains and kind of reset. The request carries the configuration itself
    (``configuration``; looked up in the built-in table by name when not given), so a worker
    process that knows only the built-in table runs a configuration of one's own as given."""

    config: str
    angle_deg: float
    seed: int = 0
    axes: Axes = PAPER_AXES
    scene: SceneOptions = field(default_factory=SceneOptions)
    #: Seeded sensing noise (``sim_cell.service.SENSING_NOISE``), on the sweep path and fused
    #: only: a sweep's repetitions differ by it as well as by the initial pose.
    sensing_noise: bool = False
    gains: Gains = CELL_GAINS
    #: ``teleport``: the sim writes the initial joints; ``motion``: the arms are driven there
    #: from where they are (the sim as a robot driver, ``SimConfig.driver``).
    reset: str = "teleport"
    #: What ``config`` names (``None``: the built-in configuration of that name).
    configuration: Configuration | None = None

    def __post_init__(self) -> None:
        if self.reset not in ("teleport", "motion"):
            raise ValueError(f"reset must be 'teleport' or 'motion', got {self.reset!r}")
        if self.configuration is None:  # by name, whatever its case: the name as the table's
            object.__setattr__(self, "configuration", find_configuration(self.config))
            object.__setattr__(self, "config", self.configuration.name)
        elif self.configuration.name != self.config:
            raise ValueError(f"the request names configuration {self.config!r} and carries "
                             f"{self.configuration.name!r}")


class _Value(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class EpisodeMetrics(_Value):
    """The paper's Table II figures of one episode (``sim_cell.summary.Metrics``, in the order
    ``cell run --json`` prints them)."""

    master: ArmMetrics
    slave: ArmMetrics
    duration_s: float
    initial_angle_deg: float
    max_depth_mm: float
    peak_net_contact_force: float


class FinalPose(_Value):
    """Where the peg was when the outcome was decided (``None``: never decided)."""

    depth_mm: float | None
    angle_deg: float | None


class EpisodeResult(_Value):
    """One episode of a paper configuration, as ``cell run`` reports it: the outcome and why,
    what was run, the metrics, the final pose, each arm's initial pose and the ticks run; the
    parameter sets each arm ran (``params``, every one its controller applied in the episode)
    and whether they were other than the configuration's from tick 0 (``params_changed``: then
    the episode is not one of ``config``, and no table may count it); the reset by motion
    before it (``--reset motion``), and the sim's truth every 10 ticks when a sweep's job
    asked for it (``trajectory``: t s, depth mm, misalignment deg, force N)."""

    outcome: str
    reason: str
    config: str
    angle_deg: float
    seed: int
    metrics: EpisodeMetrics
    final: FinalPose
    initial: dict[str, ArmPose] | None
    ticks: int
    params: dict[str, list[ParamsApplied]]
    params_changed: bool
    reset: dict[str, Any] | None = None
    trajectory: list[list[float]] | None = None

    def to_json(self) -> dict[str, Any]:
        """The JSON-compatible dict ``cell run --json`` prints (what was set)."""
        return self.model_dump(mode="json", exclude_unset=True)

    def counted(self) -> EpisodeResult:
        """This result, for a table of its configuration; raises :class:`ParamsChanged` if
        its parameters changed under it."""
        if self.params_changed:
            raise ParamsChanged(f"configuration {self.config} at {self.angle_deg:g} deg (seed "
                                f"{self.seed}) ran parameters it was not given: "
                                f"{params_line(self)}; not counted in a table")
        return self


class ParamsChanged(RuntimeError):
    """An episode whose parameters changed while it ran, offered to a table."""


def run_with_client(client: CellClient, req: EpisodeRequest,
                    timeout: float = 900.0) -> EpisodeResult:
    """Run ``req`` on the cell ``client`` talks to; return its result."""
    summary = client.run_episode(None, req.angle_deg, req.seed, params=request_params(req),
                                 until_outcome=True, timeout=timeout, reset=req.reset)
    return result_of(req, summary)


def request_params(req: EpisodeRequest) -> dict[str, dict]:
    """Each arm's ``ImpedanceParams`` fields for ``req``."""
    return {arm: arm_params(req.configuration, arm, req.axes, req.gains) for arm in ARMS}


def result_of(req: EpisodeRequest, summary: EpisodeSummary) -> EpisodeResult:
    """The result of ``req`` from the summary of the episode that ran it."""
    outcome = summary.outcome
    m = summary.metrics
    return EpisodeResult(
        outcome=outcome.outcome if outcome else "timeout",
        reason=outcome.reason if outcome else "stopped before an outcome",
        config=req.config, angle_deg=req.angle_deg, seed=req.seed,
        metrics=EpisodeMetrics(master=m.master, slave=m.slave, duration_s=m.duration_s,
                               initial_angle_deg=m.initial_angle_deg,
                               max_depth_mm=m.max_depth_mm,
                               peak_net_contact_force=m.peak_net_contact_force),
        final=FinalPose(depth_mm=outcome.depth_mm if outcome else None,
                        angle_deg=outcome.angle_deg if outcome else None),
        initial=summary.initial, ticks=summary.ticks, params=summary.params or {},
        params_changed=bool(summary.params_changed),
        **({"reset": _reset_report(summary)} if summary.reset is not None else {}))


def run_direct(req: EpisodeRequest, truth: list[Truth] | None = None) -> EpisodeResult:
    """Run ``req`` on the sweep path (``services.direct``: the sim's and both controllers' cores
    in this thread, no bus); the same result as fused or over processes. ``truth`` collects the
    sim's ground truth every 10 ticks. A reset by motion needs a cell with its messages: use
    :func:`run_request`."""
    if req.reset != "teleport":
        raise UserError("the sweep path resets by teleport only; run a reset by motion fused")
    cell = DirectCell(_sim_config(req))
    return result_of(req, cell.run(request_params(req), req.angle_deg, req.seed, truth=truth))


def _reset_report(summary: EpisodeSummary) -> dict:
    """What a reset by motion did: its phases, ticks, the workpieces' contact in it, the sim's
    joint writes (start-up only) and the stand-in driver's counts over reset and episode."""
    r = summary.reset

    def driver(s: EpisodeSummary):
        return None if s.driver is None else {a: d.model_dump() for a, d in s.driver.items()}

    return {"phases": [list(p) for p in r.phases], "ticks": r.ticks,
            "peak_net_contact_force": r.metrics.peak_net_contact_force,
            "joint_writes": summary.joint_writes,
            "driver": {"reset": driver(r), "episode": driver(summary)},
            "held_ticks": {part: {a: c.held for a, c in s.arms.items()}
                           for part, s in (("reset", r), ("episode", summary))}}


def _sim_config(req: EpisodeRequest) -> SimConfig:
    joint, ft = SENSING_NOISE if req.sensing_noise else (0.0, 0.0)
    return SimConfig(scene=req.scene, wait_for_controllers_s=30.0, joint_noise_rad=joint,
                     ft_noise_n=ft, driver=req.reset == "motion")


def run_request(req: EpisodeRequest, fused: bool = False, bus: BusConfig | None = None,
                record: str | None = None, join: bool = False,
                watch: Callable[[FusedCell], None] | None = None, cell_id: str = "fused",
                pin: bool = False) -> EpisodeResult:
    """Run ``req`` fused, or over processes: a sim and two impedance controllers started on a
    free loopback port (``bus`` sets the cell id), stopped afterwards; or with ``join`` on the
    cell already up at ``bus``. ``record``: also run the dashboard, writing that ``.rrd``;
    ``watch`` (fused): called with the cell before it runs, to add nodes of its own (the sim's
    :class:`CellTruth` collected, a controller's status followed); ``cell_id``: the fused
    cell's id; ``pin``: over processes, the sim and controllers on CPUs of their own
    (``cell up --pin``)."""
    if pin and (fused or join):
        raise UserError("--pin places the processes cell run starts: not with --fused or --join")
    if join:
        if bus is None or record or fused or req.scene != SceneOptions():
            raise UserError("--join runs on the cell at --connect as it is: no --fused, "
                            "--record or scene options")
        with joined_cell(bus, "run") as client:
            return run_with_client(client, req)
    if fused and watch is None and record is None and req.reset == "teleport":
        return run_direct(req)  # nothing listens to the messages of a fused cell: no bus
    if fused:
        cell = FusedCell(_sim_config(req), cell_id=cell_id, controller="impedance")
        if watch is not None:
            watch(cell)
        dash = None
        if record:
            rec = open_recording(cell.cell_id, save=record)
            dash = DashboardService(cell.add_node("dashboard"), rec)
        cell.serve_in_thread()
        try:
            return run_with_client(cell.client("run"), req)
        finally:
            cell.close()
            if dash is not None:
                dash.close()
                dash.bridge.rec.disconnect()
    if req.sensing_noise:
        raise UserError("sensing noise reaches only a fused cell's sim")
    sim_args = _scene_args(req.scene) + (("--driver",) if req.reset == "motion" else ())
    with cell_processes(bus, "run", extra_args={"sim": sim_args},
                        record=record, pin=pin) as (_, client):
        return run_with_client(client, req)


def _scene_args(scene: SceneOptions) -> tuple[str, ...]:
    """The sim's flags for ``scene``; only the joint-friction switch has one."""
    switch_only = SceneOptions(friction=JointFriction(enabled=scene.friction.enabled))
    if scene != switch_only:
        raise UserError("over processes, only the joint friction switch reaches the sim; "
                        "use --fused for other scene options")
    return () if scene.friction.enabled else ("--no-joint-friction",)


def params_line(r: EpisodeResult) -> str:
    """Each arm's parameter sets as run: version, who the request named, the tick applied."""
    def one(p: ParamsApplied) -> str:
        return f"v{p.version} from {p.requested_by or '?'} at tick {p.tick}"

    return "; ".join(f"{arm} " + (", ".join(one(p) for p in runs) or "none")
                     for arm, runs in r.params.items())


def print_result(r: EpisodeResult) -> None:
    m = r.metrics
    changed = " (PARAMETERS CHANGED DURING THE EPISODE: not an episode of this configuration)"
    print(f"configuration {r.config} at {r.angle_deg:g} deg (seed {r.seed}): "
          f"{r.outcome.upper()}{changed if r.params_changed else ''}")
    print(f"  {r.reason}")
    print(f"  parameters run: {params_line(r)}")
    print(f"  {'metric':28s} {'master':>10s} {'slave':>10s}")
    for key in METRIC_KEYS:
        print(f"  {key:28s} {getattr(m.master, key):10.3f} {getattr(m.slave, key):10.3f}")
    print(f"  {'movement duration (s)':28s} {m.duration_s:10.3f}")
    for arm, pose in (r.initial or {}).items():
        print(f"  initial {arm}: q {pose.q}, TCS Jacobian condition "
              f"{pose.tcs_jacobian_condition:.1f}")
    if r.reset is not None:
        rr = r.reset
        phases = ", ".join(f"{n} {t1 - t0:.2f} s" for n, t0, t1 in rr["phases"])
        print(f"  reset by motion: {phases}; workpiece contact peak "
              f"{rr['peak_net_contact_force']:.2f} N; joint writes by the sim "
              f"after start-up {rr['joint_writes']}")
        for part, counts in rr["driver"].items():
            for arm, c in (counts or {}).items():
                v = sum(c["violations"].values())
                peak = ", ".join(f"{k} {f:.2f}" for k, f in c["peak_fraction"].items())
                print(f"  driver, {part}, {arm}: {v} limit violations, {c['refused']} refused; "
                      f"peak fraction of each limit: {peak}")
