"""How far the "stiff" axes of Section III-A's analysis cases give way, and to what force.

For each case and initial error: one fused episode (seed 0, no sensing noise: the physics
alone; the paper's axes) at the stiff axes' stiffness and push given, and, from the controllers' own
status (every 10 ticks), the largest ``x* - x`` along tool x at each arm's centre of
compliance (mm: how far that stiff axis yielded), the largest turn about tool y (deg) and the
largest lateral force the flange F/T measured (N), beside the outcome. One JSON line per
episode, as it ends. (``scripts/operating_point.py`` runs the same episodes over a grid of
operating points, with the rule's quantities.)

    python scripts/stiff_axes_yield.py --stiffness 3000 300 --push 3 --angles 4,6 \\
        --cases M-rot-wrist,S-rot-wrist,MS-trans
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from dataclasses import replace

from compliant_cell.control.gains import CELL_GAINS
from compliant_cell.control.presets import ANALYSIS_CASES, CONFIGS
from compliant_cell.experiments.episode import EpisodeRequest, EpisodeResult, run_request
from compliant_cell.protocol import STATUS
from compliant_cell.protocol.messages import ARMS
from compliant_cell.sim_cell.scene import SceneOptions


def observed_run(case: str, angle: float, gains, scene: SceneOptions | None = None,
                 watch: Callable | None = None) -> tuple[EpisodeResult, dict]:
    """Run ``case`` at ``angle`` (seed 0, fused, no sensing noise) and return its result and,
    per arm, the largest ``|x* - x|`` along tool x at the CoC (``x_mm``), turn about tool y
    (``turn_y_deg``) and lateral F/T force (``lateral_n``); ``watch``: called with the cell
    too, to follow more of it."""
    most = {arm: {"x_mm": 0.0, "turn_y_deg": 0.0, "lateral_n": 0.0} for arm in ARMS}

    def follow(arm: str):
        def on_status(m) -> None:
            w, e = m.wrench_ext, m.pose_error
            most[arm]["x_mm"] = max(most[arm]["x_mm"], abs(e[0]) * 1e3)
            most[arm]["turn_y_deg"] = max(most[arm]["turn_y_deg"], math.degrees(abs(e[4])))
            most[arm]["lateral_n"] = max(most[arm]["lateral_n"], math.hypot(w[0], w[1]))
        return on_status

    def watch_all(cell) -> None:
        probe = cell.add_node("probe")
        for arm in ARMS:
            probe.subscribe(STATUS, follow(arm), arm=arm)
        if watch is not None:
            watch(cell)

    req = EpisodeRequest(case, angle, 0, gains=gains, scene=scene or SceneOptions())
    return run_request(req, fused=True, watch=watch_all, cell_id="yield"), most


def episode(case: str, angle: float, gains) -> dict:
    r, most = observed_run(case, angle, gains)
    return {"case": case, "angle_deg": angle, "prediction": CONFIGS[case].prediction,
            "outcome": r.outcome, "duration_s": round(r.metrics.duration_s, 2),
            "stiffness": [gains.stiff_k_f, gains.stiff_k_theta], "push_n": gains.push,
            **{arm: {k: round(v, 2) for k, v in m.items()} for arm, m in most.items()},
            "reason": r.reason}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=__doc__.split("\n\n", 2)[2])
    p.add_argument("--stiffness", nargs=2, type=float, metavar=("N_PER_M", "NM_PER_RAD"),
                   default=(CELL_GAINS.stiff_k_f, CELL_GAINS.stiff_k_theta))
    p.add_argument("--push", type=float, default=CELL_GAINS.push, help="N (the lead bound "
                   "is push / stiffness)")
    p.add_argument("--angles", default="4,8")
    p.add_argument("--cases", default=",".join(ANALYSIS_CASES))
    a = p.parse_args()
    k_f, k_theta = a.stiffness
    gains = replace(CELL_GAINS, stiff_k_f=k_f, stiff_k_theta=k_theta, max_lead=a.push / k_f)
    for case in a.cases.split(","):
        for angle in (float(x) for x in a.angles.split(",")):
            print(json.dumps(episode(case, angle, gains)), flush=True)


if __name__ == "__main__":
    main()
