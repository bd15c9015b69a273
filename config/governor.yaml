# Reference governor (node reference_governor). Its prediction model is the controller's
# parameter set (controller.yaml).
reference_governor:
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
    constraint_margin: 1.0        # -, the prediction checks the limits themselves (the paper); e.g. 0.9 for a mismatched plant
    stall_time: 1.0               # s, report 'stalled' after 1 s without progress towards the setpoint
    setpoint_min: 0.0             # Pa
    setpoint_max: 1.9e+7           # Pa, 10 bar below the supply pressure
