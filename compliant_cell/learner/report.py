"""``cell learn FILE``: learn from a recorded demonstration and print the result."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..control.presets import Axes
from ..protocol.errors import UserError
from .demo_file import read_demo
from .method import Learned, LearnError, NoContact, Samples, learn
from .wrench import friction_compensated

__all__ = ["LearnedFile", "LearnRun", "learn_file", "learn_main", "print_learned"]


#: ``cell learn --wrench``: where the environment wrench comes from.
WRENCHES = {
    "ft": "the flange F/T sensor",
    "est": "the paper's estimate (minus the controller wrench) with the follower's modelled "
           "joint friction taken out",
    "est-raw": "the paper's estimate as recorded (minus the controller wrench)",
}


@dataclass(frozen=True)
class LearnedFile:
    """What a recorded demonstration taught: the file, whether it was closed normally, its
    rows, the wrench learned from (a key of :data:`WRENCHES`) and the method's result."""

    file: str
    complete: bool
    rows: int
    wrench: str
    learned: Learned

    def to_json(self) -> dict[str, Any]:
        """The fields of ``cell learn --json`` (without its ``result``)."""
        return {"file": self.file, "complete": self.complete, "rows": self.rows,
                "wrench": self.wrench, **self.learned.to_dict()}

    def axes(self) -> Axes:
        """The controllers' task axes from it (raises ``ValueError`` for a desired rotation)."""
        return Axes.from_learned(self.to_json())


def learn_file(path: str, wrench: str = "ft") -> LearnedFile:
    """Read ``path`` and learn from it with the environment wrench ``wrench`` (a key of
    :data:`WRENCHES`). Raises ``DemoFileError``, :class:`~.method.NoContact` or
    :class:`~.method.LearnError`."""
    if wrench not in WRENCHES:
        raise UserError(f"unknown wrench {wrench!r}: one of {', '.join(WRENCHES)}")
    demo = read_demo(path)
    samples = demo.samples("ft" if wrench == "ft" else "est")
    if wrench == "est":
        offset = demo.meta.get("tooltip_offsets", {}).get("master")
        if offset is None:
            raise UserError(f"{path}: the recording does not say the master's tool offset")
        samples = Samples(samples.t, samples.pos, samples.rot,
                          *friction_compensated(demo.columns, float(offset)))
    try:
        result = learn(samples)
    except LearnError as err:
        raise type(err)(f"{path}: {err}") from None
    return LearnedFile(file=path, complete=demo.complete, rows=demo.rows, wrench=wrench,
                       learned=result)


def _vec(v) -> str:
    return "none" if v is None else "[" + ", ".join(f"{x:+.3f}" for x in v) + "]"


def _angle_to_axis(v, axis: int) -> float:
    return float(np.degrees(np.arccos(min(1.0, abs(v[axis])))))


def print_learned(r: dict, out=sys.stdout) -> None:
    p = lambda *a: print(*a, file=out)  # noqa: E731
    s = r["report"]["samples"]
    p(f"{r['file']}: {r['rows']} samples, {s['duration_s']:.1f} s, wrench from "
      f"{WRENCHES[r['wrench']]}"
      + ("" if r["complete"] else " (the recording did not close normally)"))
    p(f"  direction v_d      {_vec(r['direction'])}  ({_angle_to_axis(r['direction'], 2):.2f}"
      f" deg from tool z), margin {r['margin_deg']:+.2f} deg")
    rot = r["rotation"]
    p(f"  desired rotation   {_vec(r['rotation_direction'])}  (net {rot['net_deg']:.1f} deg, "
      f"work of the applied torque {rot['work_j']:+.4f} J)")
    for name, key in (("translation", "compliant_translation"), ("rotation", "compliant_rotation")):
        axes = r[key]
        p(f"  compliant {name:11s} " + (", ".join(_vec(a) for a in axes) or "none"))
    p(f"  speed              {r['speed_mps'] * 1000:.2f} mm/s along v_d, travel "
      f"{r['travel_m'] * 1000:.1f} mm")
    mu = r["report"]["mu_hat"]
    p(f"  segments: {s['moving']} moving ({s['free']} free space, {s['sector']} sectors, "
      f"{s['aligned']} aligned, {s['opposing']} opposing); "
      f"friction estimate mu_hat {'-' if mu is None else f'{mu:.3f}'}")
    d = r["report"]["direction"]
    p(f"  direction: soft margin {d['soft_margin_deg']:+.2f} deg (best "
      f"{d['best_soft_margin_deg']:+.2f}), worst single constraint "
      f"{d['worst_margin_deg']:+.1f} deg; ties within {d['tie_radius_deg']:.1f} deg of v_d; "
      f"v_d {d['to_tie_reference_deg']:.2f} deg from the teacher's intent (its motion where "
      f"the force stays under {d['quiet_force_n']:.2f} N)")
    sig = r["report"]["sigma_n"]
    for name, scale, unit in (("translation", 1e3, "mm"), ("rotation", np.degrees(1), "deg")):
        q = r["report"]["pca"][name]
        p(f"  {name} axes: travel " + ", ".join(f"{t * scale:.2f}" for t in q["travel"])
          + f" {unit}; a stiff axis's noise reaches {q['noise_travel'] * scale:.2f} {unit} "
          f"over {q['increments']} increments (sigma_n "
          f"{sig[name + ('_m' if name == 'translation' else '_rad')] * scale:.4f} {unit}); "
          + (f"a second axis needs {100 * r['report']['settings']['min_travel_share']:.0f} % "
             f"of the first's travel; " if len(q["travel"]) > 1 else "")
          + f"BIC picks k={q['bic_chosen']}, "
          + ("every model gives these axes" if q["bic_gap"] is None else
             f"next best {q['bic_gap']:.1f} worse"))
    for w in r.get("warnings", []):
        p(f"  WARNING: {w}")
    for name in ("translation", "rotation"):
        p(f"  BIC ({name}):  k  params  log L        BIC")
        for row in r["bic"][name]:
            mark = "  <- chosen" if row["chosen"] else ""
            p(f"                 {row['k']}  {row['params']:6d}  {row['log_likelihood']:10.1f} "
              f"{row['bic']:10.1f}{mark}")


@dataclass(frozen=True)
class LearnRun:
    """``cell learn``: the demonstration file, JSON instead of text, and the wrench learned
    from (a key of :data:`WRENCHES`)."""

    path: str
    as_json: bool = False
    wrench: str = "ft"


def learn_main(run: LearnRun) -> int:
    path, as_json, wrench = run.path, run.as_json, run.wrench
    try:
        result = learn_file(path, wrench)
    except NoContact as err:
        if as_json:
            print(json.dumps({"file": path, "result": "no_contact", "reason": str(err),
                              "warnings": [str(err)]}))
        print(f"cell learn: warning: nothing learned, the demonstration does not determine the "
              f"parameters: {err}", file=sys.stderr)
        return 3
    if not result.complete:
        print(f"cell learn: warning: {path} did not close normally (the recorder stopped): "
              f"learning from its {result.rows} samples", file=sys.stderr)
    for w in result.learned.warnings:
        print(f"cell learn: warning: the demonstration does not determine the parameters "
              f"well: {w}", file=sys.stderr)
    if as_json:
        print(json.dumps({"result": "ok" if not result.learned.warnings else "undetermined",
                          **result.to_json()}))
    else:
        print_learned(result.to_json())
    return 0
