"""The dataflow, checked without a network: every subscription has a publisher of the same
type and version, and each service declares exactly what it says it does."""

from __future__ import annotations

from compliant_cell.controllers.hold import HoldController
from compliant_cell.controllers.impedance import ImpedanceController
from compliant_cell.dashboard import DashboardService
from compliant_cell.learner.service import LearnerService
from compliant_cell.services.fused import FusedCell
from compliant_cell.sim_cell.client import CellClient
from compliant_cell.sim_cell.service import SimService
from compliant_cell.teleop.leader import LeaderService
from compliant_cell.teleop.recorder import DemoRecorder

SERVICES = (SimService, HoldController, ImpedanceController, CellClient, DashboardService,
            LeaderService, DemoRecorder, LearnerService)


def _declared(topics):
    return {(t.name, t.message) for t in topics}


def test_every_subscription_has_a_publisher_of_the_same_type_and_version():
    published = {(t.name, t.pattern, t.message, t.version) for s in SERVICES for t in s.PUBLISHES}
    for service in SERVICES:
        for t in service.SUBSCRIBES:
            assert (t.name, t.pattern, t.message, t.version) in published, (service, t)


def test_services_declare_what_they_describe():
    for kind, cls in (("hold", HoldController), ("impedance", ImpedanceController)):
        fused = FusedCell(controller=kind)
        nodes = {n.service: n for n in fused.nodes}
        client = fused.client()
        for node, described in ((nodes["sim"], SimService), (nodes["master"], cls),
                                (client.node, CellClient)):
            assert node.publishes == _declared(described.PUBLISHES), described
            assert node.subscribes == _declared(described.SUBSCRIBES), described
        fused.close()


def test_controllers_see_no_ground_truth():
    """Controllers subscribe to their arm's state and parameters only: nothing the sim knows
    beyond what a robot driver reports."""
    for cls in (HoldController, ImpedanceController):
        assert {t.name for t in cls.SUBSCRIBES} <= {"state", "params", "leader", "tooltip",
                                                   "motion"}


def test_every_service_may_do_what_it_declares_and_no_more_than_its_role():
    """The access control's roles (protocol/acl.py) cover each service's dataflow; a
    controller may put only on its own arm's keys."""
    from compliant_cell.protocol.acl import ROLES, router_acl

    role_of = {SimService: "sim", HoldController: "master", ImpedanceController: "master",
               LearnerService: "learner", DashboardService: "dashboard", CellClient: "operator",
               LeaderService: "operator", DemoRecorder: "operator"}
    for service, user in role_of.items():
        role = ROLES[user]
        assert {t.name for t in service.PUBLISHES} <= {t.name for t, _ in role.publishes}, service
        assert {t.name for t in service.SUBSCRIBES} <= {t.name for t, _ in role.subscribes}, service
    rules = {r["id"]: r for r in router_acl("c")["rules"]}
    assert sorted(rules["master-put"]["key_exprs"]) == [
        "cell/c/v1/master/command", "cell/c/v1/master/params/ack", "cell/c/v1/master/status",
        "cell/c/v1/master/tooltip"]
    assert "cell/c/v1/truth/cell" not in rules["operator-sub-data"]["key_exprs"]
    assert "dashboard-put" not in rules
