"""The nodes' loop protocol as ROS-free objects, driven in tests like ros2_controllers' ``update``.

- :mod:`.step_gate`: compute each step once per stamp, answer a repeated step with the same
  outputs (lockstep determinism).
- :mod:`.watchdogs`: the controller's input watchdog with its safe-state machine, the plant's
  command timeout.
- :mod:`.plant_steppers`: how the plant advances: lockstep (on the command of the current step,
  paced by a recorder) or realtime (every period, with the latest command, counting late and
  missed commands).
- :mod:`.statistics`: realtime timing statistics of the plant.

The nodes (``hydro_press_control.nodes``) decode a message, call one of these, publish.
"""
