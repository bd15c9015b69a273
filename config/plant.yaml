# Simulated press (node press_plant): the "true" plant of the paper's (1)-(10).
# Units SI; pressures gauge. Values from the paper's Table 1 unless a reason is given.
# '/**/' gives the section to this node in any namespace (launch's namespace:=, -r __ns:=)
/**/press_plant:
  ros__parameters:
    mass: 1200.0                  # kg, Table 1 (load mass m)
    area_cap: 3.8e-2              # m^2, Table 1 (A1)
    area_rod: 1.9e-2              # m^2, not in the paper: a 2:1 cylinder
    rod_pressure: 2.0e+5           # Pa, not in the paper: rod side vented through a 2 bar back-pressure valve
    supply_pressure: 2.0e+7        # Pa, Table 1 (Ps)
    tank_pressure: 0.0            # Pa, not in the paper: open tank, gauge pressure
    leakage_coefficient: 0.0      # m^3/(s Pa), Table 1 (Ct)
    bulk_modulus: 1.0e+9           # Pa, Table 1 (beta_e)
    dead_volume: 5.43e-3          # m^3, not in the paper: makes k2 h = 1e+4 1/s^2 at contact, so the
                                  #   observer poles of Table 2's k1, k2 sit at (s + 100)^2
    pump_flow_gain: 6.56e-3       # m^3/(s rad), Table 1 (k_p)
    valve_flow_gain: 1.782e-4     # m^3/(s m sqrt(Pa)): Table 1's k_q k_x = 1.782e-8 divided by k_x
    valve_position_gain: 1.0e-4   # m/V, not in the paper: +-10 V moves the spool +-1 mm
    pump_natural_frequency: 25.0  # rad/s, Table 1 (w_alpha)
    pump_damping: 1.0             # -, Table 1 (zeta_alpha)
    valve_natural_frequency: 200.0  # rad/s, Table 1 (w_v)
    valve_damping: 1.0            # -, Table 1 (zeta_v)
    swashplate_angle_max: 0.10    # rad, not in the paper: +-5.7 deg gives k_p x 0.1 = 0.656 l/s = 39 l/min
    swashplate_rate_max: 0.35     # rad/s, not in the paper: binds in the 10 -> 70 bar step, not in 10 -> 30
    valve_position_max: 1.0e-3    # m, = 10 V x k_x
    valve_velocity_max: 0.30      # m/s, = 3000 V/s x k_x
    contact_stiffness: 2.0e+8      # N/m, not in the paper: 700 kN rating reached at 3.5 mm
    contact_damping: 7.5e+4        # N s/m, not in the paper: a lightly damped ~100 Hz ram/oil/die mode
    gravity: 9.81                 # m/s^2, vertical down-stroke press: the ram weight presses too
    relief_pressure: 2.1e+7        # Pa, not in the paper: relief cracks just above Ps
    relief_flow_gain: 1.0e-9      # m^3/(s Pa): the full pump flow passes at 6.6 bar over cracking
    initial_pressure: 1.0e+6       # Pa, both case studies start at 10 bar
    pressure_noise_std: 0.0       # Pa, noise-free as in the paper; e.g. 2e+4 for a 0.2 bar sensor
    pressure_resolution: 0.0      # Pa, an ideal reading as in the paper; e.g. 1525.9 for a 14-bit ADC over
                                  #   0-250 bar (250e5 / 2^14); quantised to the nearest step after the noise
    measurement_delay: 0.0        # s, the paper's sensors are instantaneous; a whole number of step periods
                                  #   (else refused): transducer, filter and bus delay of every reading
    command_delay: 0.0            # s, the paper's commands act at once; a whole number of step periods
                                  #   (else refused): bus and amplifier latency before the actuators
    noise_seed: 0                 # -, seed of the sensor noise
    step_period: 1.0e-3           # s, = the controller's Ts (Table 2)
    substeps: 10                  # -, RK4 substeps per step: converged to < 1 Pa (see the tests)
