# Reference governor (node reference_governor). Its prediction model is the controller's
# parameter set (controller.yaml). The package's default design (docs/beyond_the_paper.md); the
# paper's is config/paper.yaml.
# '/**/' gives the section to this node in any namespace (launch's namespace:=, -r __ns:=)
/**/reference_governor:
  ros__parameters:
    mode: smooth                  # smooth (the paper's SRG), nominal (RG), lowpass (LPF), none
    prediction_horizon: 0.05      # s, T_p: gives the same decisions as Table 2's 0.3 s on the default design
                                  #   (the valve demand peaks within a few steps), at a sixth of the cost
    lowpass_time_constant: 0.17   # s, the paper's LPF baseline; also the filter ahead of the nominal RG
    feedback_gain: 25.0           # 1/s, K_f: unsaturated, (26) is a 40 ms filter (the paper: 1/0.17); 30 1/s
                                  #   rises faster (case 1 1.7x the bound) but overshoots 15 % on the box
    rate_bound: 6.0e+7             # Pa/s, M_f = 600 bar/s: the valve alone builds 60 bar in 0.1 s
    rate_bound_floor: 0.1         # -, the limiter keeps 10 % of M_f while alpha_k = 0: no frozen filter
    bisection_iterations: 10      # -, alpha_k = 1 first, then 10 halvings (resolution 1/1024)
    load_stiffness: 2.0e+8         # N/m, the press's nominal stiffness for the quasi-static piston
    prediction_disturbance: observer  # -, d = d_hat(k) held: with observer_flow measured, d_hat is the
                                  #   plant's own disturbance (leakage, model error), as in the observer
    check_valve_demand_rate: false  # -, a held reference drops (16)'s rate feedforward x_d' / h_eff in one step,
                                  #   beyond the valve's rate limit: checked, that held case 2 to 5.5x the bound;
                                  #   the allocator keeps the valve command's rate itself
    uncertainty_pump_gain: 0.0    # -, declared deviations of the true press from the nominal model: the
    uncertainty_valve_gain: 0.0   #   prediction checks the limits divided by the worst command growth
    uncertainty_bulk_modulus: 0.0  #   they allow (GovernorParameters, docs/beyond_the_paper.md); 0: the
    uncertainty_dead_volume: 0.0  #   nominal model is taken as exact
    uncertainty_load_stiffness: 0.0  # -
    uncertainty_leakage: 0.0      # m^3/(s Pa), largest leakage coefficient beyond what d_hat holds
    stall_time: 1.0               # s, report 'stalled' once 1 s passes without closing 10 % of the gap
    setpoint_min: 0.0             # Pa
    setpoint_max: 1.9e+7           # Pa, 10 bar below the supply pressure
