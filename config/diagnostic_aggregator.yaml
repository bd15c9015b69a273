# diagnostic_aggregator's analyzers for one press (the nodes in the root namespace): the
# statuses of /diagnostics grouped per node under "Press", each node's tasks expected (a node
# that stops reporting shows as missing / stale after `timeout` seconds, not as silence).
#
#   ros2 run diagnostic_aggregator aggregator_node --ros-args \
#       --params-file $(ros2 pkg prefix hydro_press_control)/share/hydro_press_control/config/diagnostic_aggregator.yaml
#   ros2 run rqt_robot_monitor rqt_robot_monitor        # reads /diagnostics_agg
#
# Status names are "<namespace/node>: <task>" (docs/nodes.md, "Diagnostics"); `contains` also
# matches a press in a namespace ("/press1/press_plant: loop"), `expected` names the root's.
# test_node_diagnostics.py checks that every status the nodes publish is matched by exactly one
# analyzer and that every expected name is published.
analyzers:
  ros__parameters:
    path: Press
    plant:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Plant
      contains: ["press_plant: "]
      expected: ["press_plant: loop", "press_plant: commands", "press_plant: watchdog"]
      remove_prefix: ["press_plant: "]
      timeout: 5.0
    controller:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Controller
      contains: ["pressure_controller: "]
      expected:
        - "pressure_controller: loop"
        - "pressure_controller: inputs"
        - "pressure_controller: safe_state"
        - "pressure_controller: pressure_sensor"
      remove_prefix: ["pressure_controller: "]
      timeout: 5.0
    governor:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Governor
      contains: ["reference_governor: "]
      expected:
        - "reference_governor: loop"
        - "reference_governor: inputs"
        - "reference_governor: governor"
      remove_prefix: ["reference_governor: "]
      timeout: 5.0
    profile:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Setpoint profile
      contains: ["pressure_profile: "]
      remove_prefix: ["pressure_profile: "]
      timeout: 5.0
    recorder:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Recorder
      contains: ["bag_recorder: "]
      remove_prefix: ["bag_recorder: "]
      timeout: 5.0
