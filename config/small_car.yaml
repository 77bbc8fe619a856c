# A small car for the small Nav2 maps (tb3_sandbox: a 4 m arena): the packaged car scaled by
# 0.2 (wheelbase 0.2 m, the same steering angle), so the planning resolution derived from it is
# 0.2 m (docs/planner.md, decision 22) and one lattice motion is a feasible arc of this car.
# Lengths scale by 0.2, times stay: v 0.2 m/s, a1/a2/a3 by 0.2^-3, 0.2^-2, 0.2^-1.
# Use: neurodyn-nav run SCENARIO --params THIS, or --ros-args --params-file THIS after the
# packaged file. Only what differs from config/neurodyn_nav.yaml is here.

neural_field_planner:
  ros__parameters:
    planning_resolution: 0.2  # [m] = 2.6 (2 pi / 24) / k_max of the car below
    robot_radius: 0.15        # [m] inflation
    xy_goal_tolerance: 0.15   # [m]
    required_movement_radius: 0.1  # [m] progress check: this far ...
    movement_time_allowance: 10.0  # [s] ... within this long

tracking_controller:
  ros__parameters:
    a1: -625.0                # [1/m^3] -5 / 0.2^3
    a2: -225.0                # [1/m^2] -9 / 0.2^2
    a3: -25.0                 # [1/m] -5 / 0.2
    v_d: 0.2                  # [m/s]
    end_lateral_tolerance: 0.1  # [m] largest |e1| at the end of the plan
    end_margin: 0.01          # [m]
    cusp_margin: 0.01         # [m]
    search_ahead: 0.6         # [m]
    search_behind: 0.2        # [m]
    replan_blend: 0.2         # [m]
    wheelbase: 0.2            # [m]
    v_max: 0.2                # [m/s]
    phi_max: 0.5976404123945914   # [rad] the packaged car's angle

scenario_driver:
  ros__parameters:
    xy_goal_tolerance: 0.15   # [m] the planner's

robot_simulator:
  ros__parameters:
    wheelbase: 0.2            # [m]
    v_max: 0.2                # [m/s]
    phi_max: 0.5976404123945914   # [rad]
