"""The nodes' loop protocol as ROS-free objects, driven in tests like ros2_controllers' ``update``.

- :mod:`.step_gate`: compute each step once per stamp, answer a repeated step with the same
  outputs (lockstep determinism).
- :mod:`.watchdogs`: the controller's input watchdog with its safe-state machine, the plant's
  command timeout.
- :mod:`.plant_steppers`: how the plant advances: lockstep (on the command of the current step,
  paced by a recorder) or realtime (every period that really passed, with the latest command,
  counting late and missed commands and overruns).
- :mod:`.statistics`: realtime timing statistics of the plant.
- :mod:`.scheduling`: real-time priority, CPU affinity and memory locking of a node's process.

The nodes (``hydro_press_control.nodes``) decode a message, call one of these, publish.
"""
