# Parameters of the pgmpc_ros nodes (standard ros__parameters form).
#
#   ros2 run pgmpc_ros pgmpc_node --ros-args --params-file config/pgmpc.yaml
#
# These values are the defaults in code (test/test_nodes_params.py checks they agree).
# Write doubles with a decimal point: a DOUBLE parameter rejects 1 but accepts 1.0.
# Only tau and rho of pgmpc_node can change at runtime (ros2 param set); the rest is
# read-only once the node runs. Note the two horizons: pgmpc_node's horizon is N, the
# plant's is the forecast length N + 1.
# The keys /**/<node> match the node in any namespace (a site: -r __ns:=/site_001); a
# plain "pgmpc_node:" would match only the root namespace, and a namespaced node would
# silently keep its defaults.

/**/plant_sim_node:
  ros__parameters:
    # Model numbers (paper, section IV).
    eta1: 0.99
    eta2: 0.95
    e_ref: 40.0
    x1_max: 2400.0
    x2_max: 33600.0
    u_max: 100.0
    x0: [1200.0, 6720.0]     # = core.price_profile.DEFAULT_X0
    price_csv: ''             # '' = the embedded profile; or a 'timestamp' file (+ 'demand')
    price_column: ''          # '' = the only numeric column besides timestamp and demand
    price_scale: 1.0          # 0.001: EUR/MWh to EUR/kWh
    price_start: ''           # ISO 8601 with offset; '' = the file's first row
    price_end: ''             # ISO 8601 with offset; '' = the end of its last row
    price_fill: ''            # 'hold': fill gaps with the last price; '' = a gap is an error
    forecast: perfect         # perfect | day_ahead (known by 13:00 local time)
    time_zone: Europe/Brussels
    steps: 1152               # exits with 0 after this many steps
    dt: 1800.0                # seconds of sim time per step
    horizon: 49               # forecast length N + 1
    lockstep: true
    command_timeout: 10.0     # wall seconds (lockstep: wait; free-running: step length)
    wait_for_controller: true
    wait_for_subscribers: 0   # e.g. 2: start once the controller and a recorder matched
    command_tolerance: 1.0e-06
    site_id: none             # hardware_id of the /diagnostics statuses ('none': no id)

/**/pgmpc_node:
  ros__parameters:
    eta1: 0.99
    eta2: 0.95
    e_ref: 40.0
    x1_max: 2400.0
    x2_max: 33600.0
    u_max: 100.0
    p_bar: 2.0
    u3_bar: 50.0
    p_bar_mode: fixed         # fixed (p_bar) | trailing_quantile (p_bar(k) of past prices)
    p_bar_window: 336         # trailing_quantile: steps of past prices (7 days)
    p_bar_quantile: 0.4       # trailing_quantile: quantile of them that is p_bar(k)
    controller: pgmpc         # pgmpc | mpc
    policy_source: inline     # inline | topic (ask policy_node)
    policy_class: pgmpc_ros.energy.model:RulePolicy
    policy_timeout: 5.0
    solver_backend: production
    solver_time_limit: 0.0    # seconds per solve; 0 = none
    horizon: 48               # N (read-only)
    gamma: 1.0
    demand: false             # true: plan with the forecast's demand e(k) (price_csv 'demand')
    tau: 1680.0               # runtime: >= 0
    rho: 1.5                  # runtime: > 0
    terminal_slack_penalty: 0.0  # 0 = hard |x(N) - x_f| <= tau (paper); > 0 = soft
    control_period: 1800.0
    trigger: pair             # pair | timer
    max_state_age: 3600.0     # ROS-time seconds a state stamp may lag (or lead) now
    stamp_tolerance: 0.001    # seconds a stamp may lie off the step grid
    state_tolerance: 1.0      # kWh outside the bounds a state is still used (else rejected)
    eta2_margin: 0.0          # commands safe also for eta2 -+ this (efficiency uncertainty)
    forecast_timeout: 0.0     # wall s a state waits for its forecast; 0 = wait
    autostart: true           # false: wait unconfigured for lifecycle change_state
    site_id: none             # hardware_id of the /diagnostics statuses ('none': no id)

/**/policy_node:
  ros__parameters:
    eta1: 0.99
    eta2: 0.95
    e_ref: 40.0
    x1_max: 2400.0
    x2_max: 33600.0
    u_max: 100.0
    p_bar: 2.0
    u3_bar: 50.0
    p_bar_mode: fixed         # fixed (p_bar) | trailing_quantile (p_bar(k) of past prices)
    p_bar_window: 336         # trailing_quantile: steps of past prices (7 days)
    p_bar_quantile: 0.4       # trailing_quantile: quantile of them that is p_bar(k)
    mode: guide               # guide | control
    policy_class: pgmpc_ros.energy.model:RulePolicy
    state_tolerance: 1.0      # control mode: kWh outside the bounds a state is still used
    demand: false             # true: step data (p, e), queries x1, x2, p, e (as pgmpc_node)
    site_id: none             # hardware_id of the /diagnostics statuses ('none': no id)

/**/bag_player_node:
  ros__parameters:
    bag: ''                   # the recording to play (required)
    mode: lockstep            # lockstep | rate
    rate: 1.0                 # rate mode: recorded seconds per wall second (1800.0: a step/s)
    command_timeout: 10.0     # lockstep: wall seconds to wait for a step's command
    wait_for_controller: true
    wait_for_subscribers: 0
