"""The failure-injection service works mid-run and rejects unknown kinds with a reason."""

from __future__ import annotations

import pytest
from rclpy.context import Context
from rclpy.node import Node

from amb_controller_node.controller_node import CONTROLLER_PREFIXES, ControllerNode
from msgs_config.srv import InjectFailure
from ntzcb_sim_node.failure_injector_node import FailureInjectorNode
from ntzcb_sim_node.plant_node import PLANT_PREFIXES, PlantNode
from rosutil import config, params_for, spinning, wait_for

pytestmark = pytest.mark.timeout(120)


def _call(client, req: InjectFailure.Request) -> InjectFailure.Response:  # type: ignore[no-untyped-def]
    fut = client.call_async(req)
    wait_for(fut.done, 20.0, "the service response")
    resp = fut.result()
    assert resp is not None
    return resp


def test_service_failure_mid_run(ros_domain: int) -> None:
    cfg = config(sim__duration=0.0, rotor__speed_rpm=10000.0)  # runs until stopped

    def build(ctx: Context) -> list[Node]:
        return [PlantNode(ctx, params_for(cfg, PLANT_PREFIXES)),
                ControllerNode(ctx, params_for(cfg, CONTROLLER_PREFIXES)),
                FailureInjectorNode(ctx, params_for(cfg, ("failure.",))),
                Node("test_client", context=ctx)]

    with spinning(ros_domain, build) as (_ctx, nodes):
        plant, controller, _inj, client_node = nodes
        client = client_node.create_client(InjectFailure, "/inject_failure")
        wait_for(lambda: client.service_is_ready(), 20.0, "the /inject_failure service")
        wait_for(lambda: plant.loop.k > 200, 30.0, "the run to be under way")

        bad = _call(client, InjectFailure.Request(kind="explode", target="left"))
        assert not bad.accepted
        assert "unknown failure kind 'explode'" in bad.reason and "left_amb_failure" in bad.reason
        bad_target = _call(client, InjectFailure.Request(kind="amb_power_loss", target="middle"))
        assert not bad_target.accepted and "target 'middle'" in bad_target.reason

        k_before = plant.loop.k
        assert plant.loop.plant.support.left_amb
        ok = _call(client, InjectFailure.Request(kind="left_amb_failure", target="left", delay=0.0))
        assert ok.accepted and ok.reason == "" and ok.event_id >= 1
        wait_for(lambda: not plant.loop.plant.support.left_amb, 20.0, "the plant to apply the failure")
        sup = plant.loop.plant.support
        assert sup.magnet and sup.right_amb
        assert plant.loop.k > k_before  # applied mid-run, at a later sample
        wait_for(lambda: not controller.core.left_active, 20.0, "the controller to drop the left AMB")
        k_after = plant.loop.k
        wait_for(lambda: plant.loop.k > k_after + 200, 30.0, "the run to continue after the failure")
        assert not plant.loop.stopped
