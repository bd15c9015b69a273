# DOB pressure controller (node pressure_controller) and its nominal model. The governor's
# prediction uses this same set. Values from the paper's Table 2 / Table 1 unless a reason is given.
pressure_controller:
  ros__parameters:
    Ts: 1.0e-3                    # s, Table 2 (T_s)
    k1: 200.0                     # 1/s, Table 2
    k2: 5.43e-8                   # m^3/(s Pa s), Table 2: with V01 = 5.43e-3 m^3, k2 h = 1e+4
    c1: 10.0                      # 1/s, Table 2
    T_da: 0.15                    # s, Table 2
    zeta_da: 1.0                  # -, Table 2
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
