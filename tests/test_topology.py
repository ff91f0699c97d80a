"""The dataflow, checked without a network: every subscription has a publisher of the same
type and version, and each service declares exactly what it says it does."""

from __future__ import annotations

from compliant_cell.protocol import MemoryHub, Node
from compliant_cell.services.client import CellClient
from compliant_cell.services.fused import FusedCell
from compliant_cell.services.hold import HoldController
from compliant_cell.sim_cell.service import SimService

SERVICES = (SimService, HoldController, CellClient)


def _declared(topics):
    return {(t.name, t.message) for t in topics}


def test_every_subscription_has_a_publisher_of_the_same_type_and_version():
    published = {(t.name, t.pattern, t.message, t.version) for s in SERVICES for t in s.PUBLISHES}
    for service in SERVICES:
        for t in service.SUBSCRIBES:
            assert (t.name, t.pattern, t.message, t.version) in published, (service, t)


def test_services_declare_what_they_describe():
    fused = FusedCell()
    nodes = {n.service: n for n in fused.nodes}
    client_node = Node(MemoryHub().transport(), "x", "client")
    CellClient(client_node)
    for node, cls in ((nodes["sim"], SimService), (nodes["master"], HoldController),
                      (client_node, CellClient)):
        assert node.publishes == _declared(cls.PUBLISHES), cls
        assert node.subscribes == _declared(cls.SUBSCRIBES), cls
    fused.close()
