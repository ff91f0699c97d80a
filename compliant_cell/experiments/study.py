"""``cell study``: how the convergence region of each configuration depends on what the paper
does not fix.

The paper gives the peg, the hole and the protocol, not the controller's gains, the joints'
residual friction, the contact friction or the contact's damping. The study varies one of them
at a time around a base point (every other setting at its base value), over the range its
sources make plausible, and
for every value finds each configuration's convergence region the sweep's way (``cell sweep``:
from ``start`` in ``step`` deg until a repetition fails). The parameters, their ranges and the
sources of the ranges are :data:`PARAMETERS`.

It then counts, per point, which of the paper's Table I orderings the cell reproduces
(:data:`ORDERINGS`: A < D, D < B, B <= E, C fails at 4 deg).

Writes ``study.csv`` (one row per parameter value, configuration and sign), ``study.md`` (the
regions and orderings per point) and ``study_<parameter>.png`` (region per configuration against
the parameter) to the output folder.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from ..control.gains import CELL_4N_PUSH, CELL_GAINS, Gains
from ..control.presets import Configuration, configurations_named
from ..protocol.errors import UserError
from ..sim_cell.scene import JointFriction, SceneOptions, restitution
from .episode import settings, settings_line
from .pool import WORKER_TIMEOUT_S, EpisodePool, Progress
from .sweep import SweepConfig, run_sweeps

__all__ = ["Parameter", "PARAMETERS", "ORDERINGS", "StudyConfig", "run_study", "orderings"]

Point = tuple[SceneOptions, Gains]


@dataclass(frozen=True)
class Parameter:
    """One thing the paper does not fix: its values (with labels) and how a value changes a
    point."""

    name: str
    label: str
    values: tuple
    labels: tuple[str, ...]
    apply: Callable[[Point, object], Point]
    source: str


def _scene(point: Point, **kw) -> Point:
    return replace(point[0], **kw), point[1]


def _gains(point: Point, **kw) -> Point:
    return point[0], replace(point[1], **kw)


_ID_STICTION = JointFriction().static  # the identified static friction, N m per joint


PARAMETERS: dict[str, Parameter] = {p.name: p for p in (
    Parameter(
        "contact_friction", "PVC on PVC friction coefficient", (0.23, 0.3, 0.4, 0.5),
        ("0.23", "0.3", "0.4", "0.5"),
        lambda pt, v: _scene(pt, pvc_friction=v),
        "PVC vendor sheets: static 0.4-0.5, kinetic about 0.23 (MuJoCo has one coefficient)"),
    Parameter(
        "contact_damping", "contact damping ratio (coefficient of restitution in the label)",
        (0.1, 0.16, 0.3, 1.0),
        tuple(f"{z:g} (e {restitution(z):.2f})" for z in (0.1, 0.16, 0.3, 1.0)),
        lambda pt, v: _scene(pt, contact_damping=v),
        "hard thermoplastics rebound with e of about 0.5-0.7 at low speeds (e 0.6: 0.16); "
        "MuJoCo's default 1 is a perfectly plastic contact (e 0)"),
    Parameter(
        "joint_stiction", "residual joint stiction (x identified; N m range in the label)",
        (0.1, 0.5, 1.0, 1.7),
        tuple(f"{s:g}x ({min(_ID_STICTION) * s:.2f}-{max(_ID_STICTION) * s:.2f})"
              for s in (0.1, 0.5, 1.0, 1.7)),
        lambda pt, v: _scene(pt, friction=replace(pt[0].friction, scale=v)),
        "real Pandas show 0.15-0.6 N m per joint at the torque interface (panda_mti's "
        "hand-tuned stiction compensation; franka_ros #249); 1x the identified values is "
        "0.15-0.36 N m, 1.7x reaches 0.6"),
    Parameter(
        "joint_breakaway", "static friction at rest (x identified) / Stribeck velocity (rad/s)",
        (None, (1.0, 0.005), (1.0, 0.01), (1.0, 0.02), (1.7, 0.01)),
        ("none", "1x / 0.005", "1x / 0.01", "1x / 0.02", "1.7x / 0.01"),
        lambda pt, v: _scene(pt, friction=replace(
            pt[0].friction, breakaway=None if v is None else v[0],
            stribeck_velocity=0.01 if v is None else v[1])),
        "the paper's explanation of C: a joint at rest is harder to start than to keep moving; "
        "real Pandas show 0.15-0.6 N m of stiction (1x is 0.15-0.36, 1.7x reaches 0.6); the "
        "Stribeck velocity is assumed"),
    Parameter(
        "stiffness", "stiff-axis stiffness (N/m, N m/rad)",
        ((200.0, 10.0), (400.0, 30.0), (1000.0, 50.0), (1500.0, 100.0)),
        ("200/10", "400/30", "1000/50", "1500/100"),
        lambda pt, v: _gains(pt, stiff_k_f=v[0], stiff_k_theta=v[1]),
        "franka_ros compliance_param.cfg: default 200/10, largest 400/30; a stiff "
        "industrial setting 1000-2000 N/m, 50-150 N m/rad"),
    Parameter(
        "lead_cap", "bound on the master's lead (mm)",
        (None, 20.0, 10.0, CELL_4N_PUSH.max_lead * 1000.0),
        ("none", "20", "10", "2.7"),
        lambda pt, v: _gains(pt, max_lead=None if v is None else v / 1000.0),
        "franka_ros follows its target without a bound; a bound limits a jammed push to "
        "k x lead: at 1500 N/m 30, 15 and 4 N, the last the push of franka_ros's largest "
        "stiffness with the 10 mm bound (400 N/m x 10 mm), to tell push from stiffness"),
    Parameter(
        "compliant_damping", "damping on compliant axes (N s/m, N m s/rad)",
        ((0.0, 0.0), (5.0, 0.25), (20.0, 1.0)),
        ("0/0", "5/0.25", "20/1"),
        lambda pt, v: _gains(pt, compliant_damping_f=v[0], compliant_damping_theta=v[1]),
        "franka_ros: 2 sqrt(k) = 0 on a zero-stiffness axis; a little viscous damping keeps "
        "a free axis from drifting"),
)}

#: The paper's Table I orderings, each a test on a table of regions (deg; ``None``: fails at
#: the first angle). A region that fails at the first angle counts as below every other.
ORDERINGS: dict[str, Callable[[dict], bool]] = {
    "A < D": lambda r: _lt(r["A"], r["D"]),
    "D < B": lambda r: _lt(r["D"], r["B"]),
    "B <= E": lambda r: not _lt(r["E"], r["B"]),
    "C fails at 4": lambda r: r["C"] is None,
}


def _lt(a, b) -> bool:
    lo = -1.0
    return (lo if a is None else a) < (lo if b is None else b)


def orderings(regions: dict) -> dict[str, bool]:
    """Which of :data:`ORDERINGS` hold on ``regions`` (configuration -> largest deg)."""
    return {name: bool(test(regions)) for name, test in ORDERINGS.items()}


@dataclass(frozen=True)
class StudyConfig:
    #: Names from :data:`PARAMETERS`, or :class:`Parameter` values of one's own.
    parameters: tuple[str | Parameter, ...] = tuple(PARAMETERS)
    configs: tuple[str, ...] = ("A", "B", "C", "D", "E")
    reps: int = 1
    start: float = 4.0
    step: float = 2.0
    stop: float = 16.0
    signs: tuple[int, ...] = (1,)
    workers: int = 2
    #: A running Dask scheduler to use instead of a local cluster (see ``cell sweep``).
    scheduler: str | None = None
    #: How long that scheduler may have no worker before the study gives up (s).
    worker_timeout_s: float = WORKER_TIMEOUT_S
    base_scene: SceneOptions = SceneOptions()
    base_gains: Gains = CELL_GAINS
    #: Configurations of one's own that ``configs`` may name beside the built-in ones (see
    #: :class:`~.sweep.SweepConfig`).
    custom: tuple[Configuration, ...] = ()

    def __post_init__(self) -> None:
        unknown = [p for p in self.parameters
                   if not isinstance(p, Parameter) and p not in PARAMETERS]
        if unknown or not self.parameters:
            raise UserError(f"unknown parameter(s) {unknown}: from {', '.join(PARAMETERS)}")
        missing = {"A", "B", "C", "D", "E"} - set(self.configs)
        if missing:
            raise UserError(f"the orderings need configurations A-E; missing {sorted(missing)}")
        configurations_named(self.configs, self.custom)


def run_study(cfg: StudyConfig, log=print, pool: EpisodePool | None = None) -> dict:
    """Run every parameter's values; return the rows and, per point, the regions and the
    orderings that hold. ``log`` gets a line per point; a progress bar counts the episodes."""
    if pool is None:
        with EpisodePool(cfg.workers, cfg.scheduler,
                         worker_timeout_s=cfg.worker_timeout_s) as own:
            return run_study(cfg, log, own)
    bar = Progress("[study]")
    try:
        return _run_study(cfg, log, pool, bar)
    finally:
        bar.close()


def _run_study(cfg: StudyConfig, log, pool: EpisodePool, bar: Progress) -> dict:
    """Every point's sweep on the pool at once (:func:`run_sweeps`); a point that is another's
    (each parameter's row holds the base point) is run once and reported under both."""
    base: Point = (cfg.base_scene, cfg.base_gains)
    named = []  # (parameter, label, point)
    for par in cfg.parameters:
        par = par if isinstance(par, Parameter) else PARAMETERS[par]
        for value, label in zip(par.values, par.labels, strict=True):
            named.append((par.name, label, par.apply(base, value)))
    distinct = list(dict.fromkeys(point for _, _, point in named))
    log(f"[study] {len(named)} points ({len(distinct)} distinct), their episodes at once")
    sweeps = dict(zip(distinct, run_sweeps(
        [SweepConfig(configs=cfg.configs, reps=cfg.reps, start=cfg.start, step=cfg.step,
                     stop=cfg.stop, signs=cfg.signs, scene=scene, gains=gains,
                     custom=cfg.custom)
         for scene, gains in distinct], bar, pool), strict=True))
    points = []
    for name, label, point in named:
        sweep = sweeps[point]
        regions = {c: row.largest_deg for c, row in sweep.configs.items()}
        held = orderings(regions)
        log(f"[study] {name} = {label}: regions {regions}; orderings held: "
            f"{sum(held.values())}/{len(held)}")
        points.append({"parameter": name, "value": label, "regions": regions,
                       "per_sign": {c: {k: getattr(row, k) for k in ("positive", "negative")
                                        if row.tried(k)}
                                    for c, row in sweep.configs.items()},
                       "orderings": held, "episodes": sweep.to_json()["episodes"]})
    return {"points": points, "config": {"reps": cfg.reps, "start": cfg.start,
                                         "step": cfg.step, "stop": cfg.stop,
                                         "signs": list(cfg.signs),
                                         "base": settings(*base)}}


def write_study(out: Path, study: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "study.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["parameter", "value", "config", "sign", "largest_deg"])
        for p in study["points"]:
            for c, signs in p["per_sign"].items():
                for sign, v in signs.items():
                    w.writerow([p["parameter"], p["value"], c, sign, "" if v is None else v])
    head = ["parameter", "value", *sorted(next(iter(study["points"]))["regions"]),
            *ORDERINGS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for p in study["points"]:
        regions = [("fails" if v is None else f"{v:g}") for _, v in sorted(p["regions"].items())]
        held = ["yes" if p["orderings"][k] else "no" for k in ORDERINGS]
        lines.append("| " + " | ".join([p["parameter"], p["value"], *regions, *held]) + " |")
    c = study["config"]
    (out / "study.md").write_text(
        f"Convergence region (deg, largest angle from which all {c['reps']} repetition(s) "
        f"succeed, {c['start']:g} to {c['stop']:g} in {c['step']:g} deg steps) per "
        "configuration, one parameter varied at a time around the base point "
        f"({settings_line(c['base'])}); then which of the paper's orderings hold.\n\n"
        + "\n".join(lines) + "\n\nSources of the ranges:\n\n"
        + "\n".join(f"- {p.name}: {p.source}" for p in PARAMETERS.values()) + "\n")
    (out / "study.json").write_text(json.dumps(study, indent=1, default=str))
    _plots(out, study)


def _plots(out: Path, study: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for name in dict.fromkeys(p["parameter"] for p in study["points"]):
        pts = [p for p in study["points"] if p["parameter"] == name]
        fig, ax = plt.subplots(figsize=(6, 3.5))
        labels = [p["value"] for p in pts]
        for k, c in enumerate(sorted(pts[0]["regions"])):
            ys = [0.0 if p["regions"][c] is None else p["regions"][c] for p in pts]
            ax.plot(range(len(pts)), [y + 0.12 * (k - 2) for y in ys], "o-", label=c)
        ax.set_xticks(range(len(pts)), labels, fontsize=8)
        ax.set_xlabel(PARAMETERS[name].label if name in PARAMETERS else name)
        ax.set_ylabel("region (deg; 0: fails at 4)")
        ax.set_title(f"convergence region against {name}")
        ax.legend(fontsize=8, ncol=5)
        fig.tight_layout()
        fig.savefig(out / f"study_{name}.png", dpi=110)
        plt.close(fig)


def print_study(study: dict) -> None:
    print("Sensitivity study: convergence region (deg) per configuration; orderings held")
    for p in study["points"]:
        regions = " ".join(f"{c}:{'fails' if v is None else f'{v:g}'}"
                           for c, v in sorted(p["regions"].items()))
        held = ", ".join(k for k, v in p["orderings"].items() if v) or "none"
        print(f"  {p['parameter']:18s} {p['value']:18s} {regions}   held: {held}")
