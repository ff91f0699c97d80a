"""Configuration F (the paper's future work): the slave's CoC follows the master's tooltip,
which the master publishes on its own key. In memory, real MuJoCo and real controllers."""

from __future__ import annotations

import numpy as np

from compliant_cell.control.presets import CONFIGS, arm_params
from compliant_cell.control.workpieces import base_to_base
from compliant_cell.services.fused import FusedCell
from compliant_cell.sim_cell.service import SimConfig


def test_the_slaves_coc_is_at_the_masters_tooltip_while_it_moves():
    cell = FusedCell(SimConfig(wait_for_controllers_s=1.0), controller="impedance")
    cell.serve_in_thread()
    client = cell.client()
    try:
        params = {arm: arm_params(CONFIGS["F"], arm) for arm in ("master", "slave")}
        summary = client.run_episode(1500, 4.0, params=params)
        assert summary.arms["slave"].applied == 1500
        master, slave = cell.controllers["master"], cell.controllers["slave"]
        # the master's tooltip at its last tick (its law's kinematics of the joints it measured)
        tip, _ = master.law.pose_at([0.0, 0.0, master.kin.tooltip_offset])
        rot, shift = base_to_base("master", "slave")
        coc, _ = slave.law.pose_at(slave.law.offset)  # the slave's CoC, its base frame
        # one tick behind (the master publishes tick k before the slave's tick k + 1); the tip
        # moves ~10 um a tick
        assert np.linalg.norm(coc - (rot @ tip + shift)) < 1e-4
        # and it is not the slave's own hole mouth: the CoC moved with the peg
        mouth, _ = slave.law.pose_at([0.0, 0.0, slave.kin.tooltip_offset])
        assert np.linalg.norm(coc - mouth) > 5e-3
    finally:
        client.control("stop")
        cell.close()


def test_f_differs_from_e_only_in_the_slaves_coc_and_the_masters_tooltip():
    e = arm_params(CONFIGS["E"], "slave")
    f = arm_params(CONFIGS["F"], "slave")
    assert e["coc"] == "tooltip" and f["coc"] == "other_tooltip"
    assert arm_params(CONFIGS["F"], "master")["publish_tooltip"] is True
    assert arm_params(CONFIGS["E"], "master")["publish_tooltip"] is False
    assert {k: v for k, v in e.items() if k != "coc"} == {k: v for k, v in f.items() if k != "coc"}
