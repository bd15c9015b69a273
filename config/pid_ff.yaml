# The saturated PID baseline, one flag away from the package's default:
#   hydro-press-sim --params config/pid_ff.yaml          (or: hydro-press-sim --control-law pid_ff)
#   ros2 launch hydro_press_control press.launch.py params_file:=.../config/pid_ff.yaml
#   a study's  params: pid_ff.yaml
# The pid_ff law (controller.pid_ff_law: PID on the valve in flow units, pump fed forward, both
# commands limited to (24)-(25) by the law itself, conditional integration) with its gains from
# config/controller.yaml, and no reference governor: the law keeps the limits by itself.
/**/pressure_controller:
  ros__parameters:
    control_law: pid_ff           # -, the baseline (dob: the package's default design)
/**/reference_governor:
  ros__parameters:
    mode: none                    # -, the setpoint goes to the controller as it is
