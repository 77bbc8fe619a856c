"""The planner node's recovery (docs/closed_loop.md, decisions 4 and 8), in this process."""

import numpy as np
import rclpy


def test_the_node_backs_up_when_the_planner_hunts():
    """A planner that hunts gets the back-up plan at once, the progress check notwithstanding."""
    from neurodyn_nav.core import planner as core
    from neurodyn_nav.core.world import GridGeometry, OccupancyMap
    from neurodyn_nav.ros.lifecycle import bring_up
    from neurodyn_nav.ros.planner_node import PlannerNode
    rclpy.init()
    try:
        node = PlannerNode()
        bring_up(node)
        planner = node._planner
        planner.set_map(OccupancyMap(GridGeometry(30, 12, 1.0, 0.0, 0.0),
                                     np.zeros((12, 30), dtype=np.int8)))
        planner.set_goal(27.5, 9.5, 0.0)
        planner.set_pose(10.5, 5.5, 0.0)
        now = node._time.now()
        node._odom = (10.5, 5.5, 0.0, now)
        status = core.PlanStatus(core.PLANNING)
        assert node._recovery(status, True, now) is None  # moving on: no recovery
        planner._visits[planner.present] = planner.hunt_visits  # back there a third time
        assert planner.hunting
        plan = node._recovery(status, True, now)
        assert plan is not None and len(plan) > 1 and node._recoveries == 1
        assert abs(plan[-1][0] - plan[0][0]) > 0.9  # a straight run of 1 m
        node._odom = (plan[-1][0], plan[-1][1], 0.0, now)
        assert node._recovery(status, True, now) is None  # backed up: replan where it stands
        assert not planner.hunting
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
