# The paper's design (Section 4), one flag away from the package's default:
#   hydro-press-sim --params config/paper.yaml
#   ros2 launch hydro_press_control press.launch.py params_file:=.../config/paper.yaml
#   ros2 run hydro_press_control pressure_controller --ros-args --params-file config/paper.yaml
# The DOB pressure controller with the paper's mid-range allocator (17) and observer (12), and the
# smooth reference governor (26)-(27) with Table 2's values. The plant is the package's
# (plant.yaml). Values from the paper's Table 2 / Table 1 unless a reason is given.
/**/pressure_controller:
  ros__parameters:
    Ts: 1.0e-3                    # s, Table 2 (T_s)
    control_law: dob              # -, the paper's DOB law (12), (16)
    k1: 200.0                     # 1/s, Table 2
    k2: 5.43e-8                   # m^3/(s Pa s), Table 2: with V01 = 5.43e-3 m^3, k2 h = 1e+4
    c1: 10.0                      # 1/s, Table 2
    T_da: 0.15                    # s, Table 2
    zeta_da: 1.0                  # -, Table 2
    allocator: midrange           # -, the paper's mid-range split (17)
    observer_flow: demand         # -, the paper's (12): the observer integrates Q_in,d
    piston_feedforward: 1.0       # -, the paper's (16): the measured piston flow A1 x_p'
    load_stiffness: 2.0e+8         # N/m, unused by the paper's (16) (piston_feedforward 1)
    tracking_pressure_weight: 1.0  # -, the paper's (16): the measured pressure x
    hold_band: 0.0                # Pa, the paper's constant gains
    hold_gain_ratio: 0.3          # -, unused with hold_band 0
    hold_observer: false          # -, unused with hold_band 0
    hold_valve_band: 0.0          # V, unused with hold_band 0
    area_cap: 3.8e-2              # m^2, Table 1
    bulk_modulus: 1.0e+9           # Pa, Table 1
    dead_volume: 5.43e-3          # m^3, see plant.yaml
    pump_flow_gain: 6.56e-3       # m^3/(s rad), Table 1
    valve_flow_gain: 1.782e-8     # m^3/(s V sqrt(Pa)), Table 1 (k_q k_x)
    valve_position_gain: 1.0e-4   # m/V, see plant.yaml: converts the measured spool position to V
    supply_pressure: 2.0e+7        # Pa, Table 1
    tank_pressure: 0.0            # Pa, open tank
    pressure_margin: 1.0e+5        # Pa, (22) never divides by less than sqrt(1 bar)
    pump_natural_frequency: 25.0  # rad/s, Table 1
    pump_damping: 1.0             # -, Table 1
    valve_natural_frequency: 200.0  # rad/s, Table 1
    valve_damping: 1.0            # -, Table 1
    u_alpha_min: -0.10            # rad, the pump's swashplate range (plant.yaml)
    u_alpha_max: 0.10             # rad
    du_alpha_min: -0.35           # rad/s, the pump's rate limit (0.35 mrad per 1 ms step)
    du_alpha_max: 0.35            # rad/s
    u_v_min: -10.0                # V, standard proportional valve input range
    u_v_max: 10.0                 # V
    du_v_min: -3000.0             # V/s, 3 V per 1 ms step
    du_v_max: 3000.0              # V/s
    limit_command_rate: false     # -, the command guard keeps the magnitude limits only: the paper's
                                  #   baselines demand rate-violating commands, and the paper counts them
    plausible_pressure_margin: 3.0e+6  # Pa, refuse a pressure 30 bar beyond [tank, supply]
    plausible_pressure_rate: 2.0e+9    # Pa/s, 20 bar per 1 ms step (see controller.yaml)
    plausible_piston_speed: 0.2   # m/s, 5x the speed the full pump and valve flow gives (0.038 m/s)
    plausible_piston_stroke: 2.0  # m, refuse a piston position beyond +- 2 m
    pid_gain: 220.0               # 1/s, the pid_ff baseline's (config/controller.yaml); unused by dob
    pid_integral_time: 0.1        # s
    pid_derivative_time: 5.0e-3   # s
    pid_derivative_filter: 2.0e-3  # s
    pid_integral_band: 3.0e+5      # Pa
/**/reference_governor:
  ros__parameters:
    mode: smooth                  # smooth (the paper's SRG), nominal (RG), lowpass (LPF), none
    prediction_horizon: 0.3       # s, Table 2 (T_p)
    lowpass_time_constant: 0.17   # s, the paper's LPF baseline; also the filter ahead of the nominal RG
    feedback_gain: 5.882352941    # 1/s, K_f = 1/0.17: unsaturated, (26) is the 0.17 s filter
    rate_bound: 8.0e+6             # Pa/s, M_f = 80 bar/s
    rate_bound_floor: 0.0         # -, the paper's (27): bound alpha_{k-1} M_f (freezes at alpha = 0)
    bisection_iterations: 10      # -, alpha_k = 1 first, then 10 halvings (resolution 1/1024)
    load_stiffness: 2.0e+8         # N/m, the press's nominal stiffness for the quasi-static piston
    prediction_disturbance: zero  # -, the predicted plant has d = 0; its observer starts from d_hat(k)
    check_valve_demand_rate: true  # -, every limit of (24)-(25) is checked
    uncertainty_pump_gain: 0.0    # -, declared deviations of the true press from the nominal model: the
    uncertainty_valve_gain: 0.0   #   prediction checks the limits divided by the worst command growth
    uncertainty_bulk_modulus: 0.0  #   they allow (GovernorParameters, docs/beyond_the_paper.md); 0: the
    uncertainty_dead_volume: 0.0  #   nominal model is taken as exact
    uncertainty_load_stiffness: 0.0  # -
    uncertainty_leakage: 0.0      # m^3/(s Pa), largest leakage coefficient beyond what d_hat holds
    stall_time: 1.0               # s, report 'stalled' once 1 s passes without closing 10 % of the gap
    setpoint_min: 0.0             # Pa
    setpoint_max: 1.9e+7           # Pa, 10 bar below the supply pressure
