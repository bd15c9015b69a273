# Parameters of the nodes beyond the core sets of plant.yaml, controller.yaml, governor.yaml and
# profile.yaml: how each node runs its loop (timing, watchdogs, start-up, diagnostics). Declared
# (unit, range, read-only) in hydro_press_control/node_parameters.py; tabled in docs/nodes.md.
# The nodes take these values as their defaults; a --params-file, -p or launch argument overrides
# them. '/**/' gives the section to the node in any namespace (launch's namespace:=, -r __ns:=)
/**/press_plant:
  ros__parameters:
    diagnostic_period: 1.0        # s, diagnostic_updater's default period
    thread_priority: 0            # -, normal scheduling: SCHED_FIFO needs root or CAP_SYS_NICE and
                                  #   takes a core from everything else; 80 on a dedicated machine
                                  #   (README "Realtime": what it buys on a busy one)
    cpu_affinity: ""              # -, every CPU
    lock_memory: false            # -, no mlockall: it needs CAP_IPC_LOCK and pins ~600 MB a node
                                  #   (press_plant measured: 594 MB resident, 236 MB without)
    timing_mode: lockstep         # -, the plant is the time source: runs equal simulate() to 1e-12
    republish_period: 0.1         # s, a step whose command has not come is published again (start-up,
                                  #   restarts); long against a step, short against discovery
    wait_for_subscribers: 1       # -, publish step 0 once pressure has a subscriber
    clock_period: 0.01            # s, /clock at 100 Hz of simulated time, as Gazebo's publish_rate:
                                  #   rclpy's TimeSource costs ~90 us per message
    stop_time: 0.0                # s, never stop
    status_period: 0.5            # s, plant_status twice a second
    wait_for_recorder: true       # -, a lockstep run never outruns a recorder: no sample is lost
    recorder_lead: 40             # -, below the publishers' history of 100
    command_timeout: 0.1          # s, 100 missed 1 ms steps: a dead controller, not a late one
    late_warn_fraction: 0.05      # -, WARN from 5 % late commands
    late_error_fraction: 0.25     # -, ERROR from 25 %
    missed_warn_fraction: 0.05    # -, the same for steps integrated without their command
    missed_error_fraction: 0.25   # -
    overrun_warn_fraction: 0.01   # -, WARN once 1 % of the periods had no sample (10 a second at
                                  #   1 kHz: the plant falls behind the wall clock, not just jitter)
    overrun_error_fraction: 0.1   # -, ERROR from 10 %: the loop runs far slower than Ts
/**/pressure_controller:
  ros__parameters:
    diagnostic_period: 1.0        # s
    thread_priority: 0            # -, normal scheduling: SCHED_FIFO needs root or CAP_SYS_NICE and
                                  #   takes a core from everything else (see press_plant)
    cpu_affinity: ""              # -, every CPU
    lock_memory: false            # -, no mlockall: it needs CAP_IPC_LOCK and pins ~600 MB a node
                                  #   (press_plant measured: 594 MB resident, 236 MB without)
    timing_mode: lockstep         # -, step k from the inputs stamped t_k
    input_timeout: 0.5            # s, realtime: safe state after 500 steps without fresh inputs
    measurement_timeout_periods: 20.0  # -, realtime: 20 ms at Ts = 1 ms: a 300 ms blackout during a
                                  #   rise peaks at 51.5 bar (5 Ts: 42.8, held: 164; bench_blackout.py),
                                  #   while a loaded machine's pauses (up to 20-30 ms at load 19 on 2
                                  #   cores) fire 5 Ts some 50 times a second and 20 Ts not at all
    step_warn_fraction: 0.05      # -, WARN from 5 % unanswered or late samples (as the plant's late_*)
    step_error_fraction: 0.25     # -, ERROR from 25 %
    sensor_fault_detection: true  # -, no false alarm on the 64 corners of the declared box at 0.2 bar
                                  #   noise, with and without the sensor delays, on config/profiles/
                                  #   (test/test_sensor_faults.py; docs/faults.md)
    sensor_fault_window: 0.03     # s, 30 periods: several times the observer's 2 / k1 = 5 ms, short
                                  #   enough that a freeze is caught ~90 ms after a setpoint step
    sensor_fault_frozen_change: 2.0e+5  # Pa, 2 bar: 7x the noise of a difference of two 0.2 bar samples
    sensor_fault_frozen_ratio: 0.2  # -, the declared box keeps the true change above 0.54 of the least
                                  #   change (h within 0.7/1.3 .. 1.3/0.7 of nominal): 0.2 leaves noise room
    sensor_fault_flow_uncertainty: 0.2  # -, the declared box: pump and valve gain +-20 %
    sensor_fault_leakage_max: 2.8e-11  # m^3/(s Pa), the declared box's largest leakage (12 l/min at 70 bar)
    sensor_fault_load_stiffness: 2.0e+8  # N/m, plant.yaml's contact_stiffness
    sensor_fault_contact_pressure: -2.0979e+5  # Pa, (A2 P2 - m g) / A1 of plant.yaml: -2.1 bar
    sensor_fault_load_uncertainty: 0.3  # -, the declared box: load stiffness +-30 %
    sensor_fault_load_margin: 3.0e+5  # Pa, 3 bar: the ram's damping and inertia (0.1 s low-pass: noise
                                  #   0.014 bar); the box's worst corner reached 0.95 of the bound
/**/reference_governor:
  ros__parameters:
    diagnostic_period: 1.0        # s
    thread_priority: 0            # -, normal scheduling: SCHED_FIFO needs root or CAP_SYS_NICE and
                                  #   takes a core from everything else (see press_plant)
    cpu_affinity: ""              # -, every CPU
    lock_memory: false            # -, no mlockall: it needs CAP_IPC_LOCK and pins ~600 MB a node
                                  #   (press_plant measured: 594 MB resident, 236 MB without)
    timing_mode: lockstep         # -
    controller_parameters_file: ""  # -, empty: the package's controller.yaml
    controller_node: pressure_controller  # -, whose effective_parameters the prediction follows
    wait_for_setpoint: false      # -, hold the measured pressure until a setpoint comes
    max_setpoint_lead: 1.0        # s, a setpoint stamped further ahead is from another clock
    setpoint: -1.0                # Pa, none: setpoints come on pressure_setpoint until an operator
                                  #   sets one (ros2 param set ... setpoint 3.0e6, acknowledged)
/**/pressure_profile:
  ros__parameters:
    diagnostic_period: 1.0        # s
    sample_period: 1.0e-3         # s, = the controller's Ts (controller.yaml; a test checks it)
    wait_for_subscribers: 1       # -, the governor
    wait_for_pressure: true       # -, and the plant (or a driver) is up
    preview: 0.1                  # s, 100 steps ahead: longer than any message latency
/**/bag_recorder:
  ros__parameters:
    diagnostic_period: 1.0        # s
    output: hydro_press_%Y_%m_%d-%H_%M_%S  # -, in the working directory, named by the start time
                                  #   (as ros2 bag record's rosbag2_<date>-<time>)
    storage: mcap                 # -, ros2 bag's default; sqlite3 on request
    topics: []                    # -, the contract's topics and the nodes' effective_parameters
    qos_depth: 10000              # -, 10 s of a 1 kHz topic should the recorder fall behind
    stop_after_s: 0.0             # s, never
    max_messages: 0               # -, no limit
    log_time: auto                # -, exact step times in lockstep (use_sim_time), else reception
    progress_period: 0.005        # s, 5 steps of 1 ms: far below the plant's recorder_lead of 40
    gap_periods: 20.0             # -, the controller's measurement_timeout_periods: a gap is a
                                  #   stretch the controller would call a lost measurement
