# DOB pressure controller (node pressure_controller) and its nominal model. The governor's
# prediction uses this same set. Values from the paper's Table 2 / Table 1 unless a reason is given.
# The package's default design (docs/beyond_the_paper.md); the paper's is config/paper.yaml.
# '/**/' gives the section to this node in any namespace (launch's namespace:=, -r __ns:=)
/**/pressure_controller:
  ros__parameters:
    Ts: 1.0e-3                    # s, Table 2 (T_s)
    control_law: dob              # -, the DOB law (12), (16); pid_ff: the saturated PID baseline (pid_* below)
    k1: 400.0                     # 1/s, twice Table 2's: observer error poles at (s + 200)^2 ...
    k2: 2.172e-7                  # m^3/(s Pa s), ... with k2 h = 4e+4 (Table 2: 5.43e-8, (s + 100)^2): d_hat
                                  #   follows a press 20-30 % off the model fast enough not to overshoot
    c1: 50.0                      # 1/s, 5x Table 2's: a press off the model (h 0.54x, valve -20 %) leaves d_hat
                                  #   behind the flow when the valve closes; the error decays in 20 ms (30 1/s:
                                  #   11 % staircase overshoot on the box, 7.7 % here); 60 1/s cycles at
                                  #   13.7 bar p-p with a 20 ms sensor delay (its phase at 60 rad/s: 69 deg)
    T_da: 0.5                     # s, slower than Table 2's 0.15: the valve makes the transients, the pump
                                  #   the steady flow; a faster pump share overshoots on a mismatched press
    zeta_da: 1.0                  # -, Table 2
    allocator: constraint_aware   # -, pump share limited to (24); the valve makes up what the measured
                                  #   swashplate does not deliver (no pump-lag ringing); midrange: the paper
    observer_flow: measured       # -, the observer integrates the flow of the measured swashplate and
                                  #   spool: no windup, d_hat is the true disturbance; demand: the paper
    piston_feedforward: 0.0       # -, (16) with h / (1 + h A1^2 / load_stiffness), the quasi-static piston, in
                                  #   place of the measured A1 x_p' (1: the paper): fed back, the measured
                                  #   piston velocity is a positive feedback of the pressure's rate through
                                  #   the load, which overshot 28 % on a soft press (docs/beyond_the_paper.md)
    load_stiffness: 2.0e+8         # N/m, the quasi-static piston of (16), as reference_governor.load_stiffness
    tracking_pressure_weight: 0.3  # -, (16) tracks x_hat + 0.3 (x - x_hat): 0.2 bar noise moves the valve
                                  #   30 % less (at c1 30: 137 -> 94 V/s; box staircase 11.0 -> 11.6 %)
    hold_band: 0.9e+5              # Pa, within 0.9 bar (4.5x a 0.2 bar rms sensor's noise) of the reference ...
    hold_gain_ratio: 0.2          # -, ... c1 and the observer's poles fall to 0.2x at zero error: at 0.2 bar
                                  #   noise 18 V/s valve motion and 0.002 bar bias (constant gains at c1 60:
                                  #   123 V/s, 0.025 bar); a 20 ms sensor delay no longer cycles
    hold_observer: true           # -, the observer's bandwidth too (only c1: 90 V/s, 0.04 bar at c1 60)
    hold_valve_band: 1.0          # V, ... but not while the measured spool is beyond 1 V (the valve still busy,
                                  #   d_hat unwinding): staircase plateau-end error on the box 0.38 -> 0.11 bar;
                                  #   20 ms sensor delay 0.36 bar p-p (keyed on the command sent last, 0.5 V
                                  #   cycled at 0.7 bar p-p with that delay, 2 V left 0.13 bar on the staircase)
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
    limit_command_rate: true      # -, the command guard keeps the rate limits too (config/paper.yaml: false)
    plausible_pressure_margin: 3.0e+6  # Pa, refuse a pressure 30 bar beyond [tank, supply]
    plausible_pressure_rate: 2.0e+9    # Pa/s, 20 bar per 1 ms step: 7x the fastest the pump and valve
                                  #   can change it at contact, h(0) (k_p u_alpha_max + k_q k_x u_v_max sqrt(Ps))
    plausible_piston_speed: 0.2   # m/s, 5x the speed the full pump and valve flow gives (0.038 m/s)
    plausible_piston_stroke: 2.0  # m, refuse a piston position beyond +- 2 m
    # The pid_ff baseline (control_law: pid_ff; config/pid_ff.yaml runs it with governor none), unused
    # by dob. Tuned over the 64 corners of the box (pump/valve gain +-20 %, bulk modulus, dead volume,
    # load stiffness +-30 %, leakage 0 or 2.8e-11) on the staircase 10-25-45-65-40-15 bar, 0.4 s a step,
    # and on cases 1 and 2 (docs/beyond_the_paper.md, "The baseline"):
    pid_gain: 220.0               # 1/s, K_c: the stiff corners (h 1.9x nominal, valve +20 %) bound it (250: 2.98 %
                                  #   overshoot; without the band it cycled at +-0.4 bar), 190 is slower (case 1 1.11x)
    pid_integral_time: 0.1        # s, T_i: with the band below; 0.05 s overshoots 3.1-3.4 %, 0.3 s (no band)
                                  #   leaves 0.57 bar at a leaking corner's plateau end (0.11 bar at 0.1 s)
    pid_derivative_time: 5.0e-3   # s, T_d: half the valve's lag 2 zeta_v / w_v; 4 ms overshoots 4.2 %, 7 ms 3.7 %
                                  #   and case 1 rises 1.16x the bound
    pid_derivative_filter: 2.0e-3  # s, T_f: a 2 ms low-pass on the derivative (1 ms: 2.9 % overshoot)
    pid_integral_band: 3.0e+5      # Pa, integrate only within 3 bar of the reference: the integral no longer
                                  #   grows during a large step's approach (the soft corners' overshoot:
                                  #   2.28 % against 3.03 % at 5 bar and 3.96 % without a band, T_i = 0.1 s)
