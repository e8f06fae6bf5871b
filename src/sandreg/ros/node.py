"""``sandreg ros``: a ROS 2 node that plans a route through goals on the map it is sent.

Topics (standard messages only; the map frame is ``map``):

* subscribes ``/map`` (``nav_msgs/OccupancyGrid``, transient-local as map_server publishes
  it) and ``/sandreg/goals`` (``geometry_msgs/PoseArray``, in the map frame);
* publishes ``/sandreg/path`` (``nav_msgs/Path``: the closed tour, or the route, through
  every goal) and ``/sandreg/waypoints`` (``geometry_msgs/PoseArray``: the goals in visiting
  order, each facing along the path, ready for nav2's ``FollowWaypoints``); with
  ``robots`` > 1 also ``/sandreg/robot<k>/path`` and ``/sandreg/robot<k>/waypoints`` for each
  robot (the first robot's on the plain topics).  Published transient-local: a late
  subscriber gets the latest plan.

Parameters: ``planner`` (default sandreg's default planner), ``robot_radius`` (metres),
``closed`` (return to the start), ``fixed_start`` (the first pose of the goals is the
robot's start, not a goal), ``robots`` (with ``fixed_start``: the depot), ``objective``,
``unknown`` (``occupied`` or ``free``), ``seed``.  Every new goal set or map is planned
again; each plan logs one line with its timings.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from sandreg._extras import require


def main(ros_args: list[str]) -> int:
    """Run the node until it is stopped (Ctrl-C or SIGTERM); ``ros_args``: after
    ``--ros-args`` (``-p planner:=oracle`` ...)."""
    rclpy = require("rclpy", "sandreg ros")
    require("nav_msgs", "sandreg ros")
    require("geometry_msgs", "sandreg ros")
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=["sandreg", "--ros-args", *ros_args] if ros_args else None)
    node = _make_node()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


def _make_node() -> Any:
    from geometry_msgs.msg import Pose, PoseArray, PoseStamped
    from nav_msgs.msg import OccupancyGrid, Path
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from sandreg.planners.base import DEFAULT_PLANNER
    from sandreg.ros.convert import grid_to_map, headings, quaternion_of_yaw, yaw_of_quaternion

    latched = QoSProfile(
        depth=1,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
        reliability=ReliabilityPolicy.RELIABLE,
    )

    class SandregNode(Node):
        def __init__(self) -> None:
            super().__init__("sandreg")
            for name, default in (
                ("planner", DEFAULT_PLANNER), ("robot_radius", 0.0), ("closed", True),
                ("fixed_start", False), ("robots", 1), ("objective", "makespan"),
                ("unknown", "occupied"), ("seed", 0),
            ):  # fmt: skip
                self.declare_parameter(name, default)
            self.map: Any = None
            self.goals: np.ndarray | None = None
            self.create_subscription(OccupancyGrid, "/map", self._on_map, latched)
            self.create_subscription(PoseArray, "/sandreg/goals", self._on_goals, 10)
            self.pubs: dict[str, Any] = {}
            self.get_logger().info("sandreg: waiting for /map and /sandreg/goals")

        def _param(self, name: str) -> Any:
            return self.get_parameter(name).value

        def _pub(self, kind: Any, topic: str) -> Any:
            if topic not in self.pubs:
                self.pubs[topic] = self.create_publisher(kind, topic, latched)
            return self.pubs[topic]

        def _on_map(self, msg: Any) -> None:
            info = msg.info
            q = info.origin.orientation
            origin = (info.origin.position.x, info.origin.position.y,
                      yaw_of_quaternion(q.x, q.y, q.z, q.w))  # fmt: skip
            try:
                occ = grid_to_map(msg.data, info.width, info.height, info.resolution, origin,
                                  unknown=str(self._param("unknown")))  # fmt: skip
                radius = float(self._param("robot_radius"))
                self.map = occ.inflate(radius_m=radius) if radius > 0 else occ
            except Exception as exc:  # a map we cannot plan on: say so, keep the old one
                self.get_logger().error(f"sandreg: map refused: {exc}")
                return
            self._plan()

        def _on_goals(self, msg: Any) -> None:
            self.goals = np.array([[p.position.x, p.position.y] for p in msg.poses], float)
            self._plan()

        def _plan(self) -> None:
            if self.map is None or self.goals is None:
                return
            t0 = time.perf_counter()
            try:
                routes = self._routes()
            except Exception as exc:  # bad goals, a planner that fails: one line, keep going
                self.get_logger().error(f"sandreg: no plan: {' '.join(str(exc).split())}")
                return
            for k, (path_px, stops_px, _) in enumerate(routes):
                suffix = [""] if k == 0 else []
                if len(routes) > 1:
                    suffix.append(f"/robot{k}")
                frame = self.map.frame
                path = frame.pixel_to_world(path_px)
                stops = frame.pixel_to_world(stops_px) if len(stops_px) else np.zeros((0, 2))
                yaws = headings(path, stops)
                for s in suffix:
                    self._pub(Path, f"/sandreg{s}/path").publish(self._path_msg(path))
                    self._pub(PoseArray, f"/sandreg{s}/waypoints").publish(
                        self._poses_msg(stops, yaws)
                    )
            cost = sum(r.cost for _, _, r in routes) * self.map.frame.resolution
            self.get_logger().info(
                f"sandreg: planned {len(self.goals)} poses with {self._param('planner')}, "
                f"{len(routes)} route(s), {cost:.2f} m, {time.perf_counter() - t0:.3f} s "
                f"({'; '.join(f'{n} {v * 1e3:.0f} ms' for n, v in routes[0][2].timings.items())})"
            )

        def _routes(self) -> list[tuple[np.ndarray, np.ndarray, Any]]:
            """Per robot: the path and the stops to publish (pixels), and the result."""
            from sandreg.planners import plan_tour
            from sandreg.planners.fleet import plan_routes

            assert self.goals is not None
            px = self.map.frame.world_to_pixel(self.goals)
            fixed = bool(self._param("fixed_start"))
            robots = int(self._param("robots"))
            start, goals = (px[0], px[1:]) if fixed else (None, px)
            planner, seed = str(self._param("planner")), int(self._param("seed"))
            if robots > 1:
                if start is None:
                    raise ValueError("robots > 1 needs fixed_start (the depot)")
                f = plan_routes(self.map, goals, planner, depot=start, robots=robots,
                                objective=str(self._param("objective")), seed=seed)  # fmt: skip
                out: list[tuple[np.ndarray, np.ndarray, Any]] = []
                for r, visits in zip(f.routes, f.visits):
                    if r is None:
                        out.append((start[None], np.zeros((0, 2)), _Still()))
                    else:
                        out.append((r.path, np.vstack([goals[visits], start]), r))
                return out
            closed = bool(self._param("closed"))
            r = plan_tour(self.map, goals, planner, seed=seed, start=start, closed=closed)
            if not r.success:
                raise ValueError(r.message)
            order = r.order[1:] if start is not None else r.order
            return [(r.path, r.goals[order], r)]

        def _path_msg(self, path: np.ndarray) -> Any:
            msg = Path()
            msg.header.frame_id = "map"
            msg.header.stamp = self.get_clock().now().to_msg()
            for x, y in path:
                pose = PoseStamped()
                pose.header = msg.header
                pose.pose.position.x, pose.pose.position.y = float(x), float(y)
                pose.pose.orientation.w = 1.0
                msg.poses.append(pose)
            return msg

        def _poses_msg(self, stops: np.ndarray, yaws: np.ndarray) -> Any:
            msg = PoseArray()
            msg.header.frame_id = "map"
            msg.header.stamp = self.get_clock().now().to_msg()
            for (x, y), yaw in zip(stops, yaws):
                pose = Pose()
                pose.position.x, pose.position.y = float(x), float(y)
                qx, qy, qz, qw = quaternion_of_yaw(float(yaw))
                pose.orientation.x, pose.orientation.y = qx, qy
                pose.orientation.z, pose.orientation.w = qz, qw
                msg.poses.append(pose)
            return msg

    return SandregNode()


class _Still:
    """A robot given no goal: it stays at the depot."""

    def __init__(self) -> None:
        self.cost = 0.0
        self.timings: dict[str, float] = {}
