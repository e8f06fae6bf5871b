"""``sandreg ros`` end to end: a real node process and a real rclpy client on localhost
(``ROS_LOCALHOST_ONLY=1``, a domain of its own), over DDS."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from sandreg.scenarios import load_scenario

rclpy = pytest.importorskip("rclpy")
pytestmark = pytest.mark.slow


def _grid_msg(occ: np.ndarray, resolution: float, origin: tuple[float, float]):  # type: ignore[no-untyped-def]
    from nav_msgs.msg import OccupancyGrid

    msg = OccupancyGrid()
    msg.header.frame_id = "map"
    h, w = occ.shape
    msg.info.resolution = resolution
    msg.info.width, msg.info.height = w, h
    msg.info.origin.position.x, msg.info.origin.position.y = origin
    msg.info.origin.orientation.w = 1.0
    msg.data = np.where(occ[::-1], 100, 0).astype(np.int8).reshape(-1).tolist()
    return msg


def test_the_node_answers_a_map_and_goals_with_a_path_and_ordered_waypoints() -> None:
    from geometry_msgs.msg import Pose, PoseArray
    from nav_msgs.msg import OccupancyGrid, Path
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    env = dict(os.environ, ROS_LOCALHOST_ONLY="1", ROS_DOMAIN_ID=str(40 + os.getpid() % 150))
    node = subprocess.Popen(
        [sys.executable, "-m", "sandreg", "ros", "--ros-args", "-p", "planner:=oracle",
         "-p", "fixed_start:=true"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    sc = load_scenario("complex")
    res, origin = 0.05, (-3.0, -2.0)
    frame_h = sc.map.shape[0]

    def world(p: np.ndarray) -> tuple[float, float]:
        return origin[0] + p[0] * res, origin[1] + (frame_h - p[1]) * res

    start = np.array([20.5, 20.5])
    poses = [start, *sc.goals]
    got: dict[str, object] = {}
    os.environ["ROS_LOCALHOST_ONLY"], os.environ["ROS_DOMAIN_ID"] = "1", env["ROS_DOMAIN_ID"]
    rclpy.init()
    try:
        client = rclpy.create_node("sandreg_test_client")
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)  # fmt: skip
        map_pub = client.create_publisher(OccupancyGrid, "/map", latched)
        goal_pub = client.create_publisher(PoseArray, "/sandreg/goals", 10)
        client.create_subscription(Path, "/sandreg/path", lambda m: got.update(path=m), latched)
        client.create_subscription(
            PoseArray, "/sandreg/waypoints", lambda m: got.update(waypoints=m), latched
        )
        map_pub.publish(_grid_msg(sc.map.occupied, res, origin))
        goals = PoseArray()
        goals.header.frame_id = "map"
        for p in poses:
            pose = Pose()
            pose.position.x, pose.position.y = world(p)
            pose.orientation.w = 1.0
            goals.poses.append(pose)
        sent = None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not {"path", "waypoints"} <= set(got):
            # (re)send the goals until the node has them: discovery takes a moment
            if sent is None or time.monotonic() - sent > 2.0:
                goal_pub.publish(goals)
                sent = time.monotonic()
            rclpy.spin_once(client, timeout_sec=0.1)
        latency = time.monotonic() - (sent or deadline)
        assert {"path", "waypoints"} <= set(got), node.stdout and ""
    finally:
        rclpy.shutdown()
        node.send_signal(signal.SIGINT)
        try:
            out, _ = node.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            node.kill()
            out, _ = node.communicate()
    assert "planned 13 poses with oracle" in out, out[-2000:]
    path = np.array([(p.pose.position.x, p.pose.position.y) for p in got["path"].poses])  # type: ignore[attr-defined]
    waypoints = got["waypoints"].poses  # type: ignore[attr-defined]
    assert got["path"].header.frame_id == "map"  # type: ignore[attr-defined]
    # the path starts and ends at the robot's start and passes every goal, collision-free
    np.testing.assert_allclose(path[0], world(start), atol=1e-6)
    np.testing.assert_allclose(path[-1], world(start), atol=1e-6)
    px = np.stack([(path[:, 0] - origin[0]) / res, frame_h - (path[:, 1] - origin[1]) / res], 1)
    assert sc.map.path_free(px)
    targets = np.array([world(g) for g in sc.goals])
    assert all(np.min(np.hypot(*(path - t).T)) < 1e-6 for t in targets)
    # the waypoints: every goal once, in the path's order, then the start; facing the path
    stops = np.array([(p.position.x, p.position.y) for p in waypoints])
    assert len(stops) == len(sc.goals) + 1
    np.testing.assert_allclose(stops[-1], world(start), atol=1e-6)
    first = [int(np.flatnonzero(np.hypot(*(path - s).T) < 1e-6)[0]) for s in stops[:-1]]
    assert first == sorted(first) and len(set(first)) == len(first)
    for s, p in zip(stops[:-1], waypoints[:-1]):
        i = int(np.flatnonzero(np.hypot(*(path - s).T) < 1e-6)[0])
        d = path[i + 1] - path[i]
        yaw = 2 * math.atan2(p.orientation.z, p.orientation.w)
        assert math.cos(yaw - math.atan2(d[1], d[0])) > 0.999
    assert latency < 30
    print(f"node end-to-end latency {latency:.3f} s")
