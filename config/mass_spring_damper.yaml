# A second plant (interface generality): mass-spring-damper x2' = -(k x1 + c x2) + u, k, c ±25%,
# with the Section 5 hysteresis and Theorem 3.1 (lambda = 5, epsilon = 0.05).
# Every value is under /** : rcl gives it to every node in any namespace (-r __ns:=/robot1)
# and a '-p name:=value' after --params-file overrides it; each node reads only what it
# declares (the comments name the readers).
# Load with:  ros2 run hyst_vsc_ros <node> --ros-args --params-file <this file>
#        or:  hyst-vsc bringup <this file>      (all three nodes)   hyst-vsc simulate <this file>
# Initial conditions: x = (1.0, 0.0), v = 0, u mid-loop.
# m_s = m_i = 1.0 are this package's choice (the paper does not give them).
# TRUE plant and actuator parameters are drawn from the rho.* boxes with 'seed'
# (plant ±25%, m_j ±15%, c_j ±35% as in Section 5); seed: -1 means true = nominal.
/**:
  ros__parameters:
    # sim: lockstep on the plant's /clock, a run equals its offline simulation (docs/clock-modes.md)
    clock: sim
    # sim: at most real_time_factor simulated s per wall s (0: as fast as possible); a u
    # later than step_timeout wall seconds is a late step (the held u is applied)
    real_time_factor: 1.0
    step_timeout: 1.0
    # wall: the controller computes on each fresh joint state (event) or on a timer
    control_trigger: event
    # start once the recorder reads every topic (bringup --record / record:=true set it)
    wait_for_recorder: false
    # wall mode on a loaded machine: SCHED_FIFO priority 1-99 of each node (0: normal)
    rt_priority: 0
    # read by: actuator, controller
    hysteresis:
      m_r: 5.0
      m_l: 8.0
      m_t: 0.7
      m_b: 0.5
      m_s: 1.0
      m_i: 1.0
      c_r: 1.0
      c_t: 1.0
      c_l: -1.0
      c_b: -1.0
    # read by: plant, actuator, controller
    rho:
      m_t: 0.105
      m_l: 1.2
      m_r: 0.75
      m_b: 0.075
      m_s: 0.15
      m_i: 0.15
      c_t: 0.35
      c_l: 0.35
      c_r: 0.35
      c_b: 0.35
      alpha1: 0.25
      alpha2: 0.875
      alpha3: 8.58375
      k: 1.0
      c: 0.125
      omega2: 3.67875
      beta: 0.05
      d: 0.0
    # read by: plant, controller
    plant:
      model: mass_spring_damper
      alpha1: 1.0
      alpha2: 3.5
      alpha3: 34.335
      k: 4.0
      c: 0.5
      omega2: 14.715
      beta: 0.2
    # read by: plant, actuator
    seed: 1
    # read by: plant, actuator, controller
    initial:
      v: 0.0
      x1: 1.0
      x2: 0.0
      u_mode: mid
    # read by: no node (offline runs and bringup)
    experiment:
      duration: 5.0
    # read by: plant
    plant_rate_hz: 1000.0
    integration_step: 0.0001
    # read by: controller
    control_rate_hz: 1000.0
    law: theorem
    lambda: 5.0
    epsilon: 0.05
    x_ref: 0.0
    theta_rule: fraction
    theta_fraction: 0.5
    theta_offset: 0.1
    working_point:
      method: bound
      bank_size: 32
      margin: 0.0
    baseline:
      kp: 40.0
      kd: 10.0
      eta: 0.5
    stale_periods: 20
