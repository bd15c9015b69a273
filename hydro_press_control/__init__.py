"""Load pressure control of a pump and valve driven hydraulic press.

The press is fed by a variable displacement pump and a proportional valve at once.  The core
modules (parameters, model, plant, controller, governor, simulation, metrics, plots) import no
rclpy; the ROS 2 nodes live in :mod:`hydro_press_control.nodes`, the rosbag2 tools in
:mod:`hydro_press_control.bag` and the command-line programs in :mod:`hydro_press_control.cli`.
"""

__version__ = "0.1.0"
