"""ROS-free numerical core (numpy; numba optional, see batch).

Modules
-------
hysteresis     extended hysteresis characteristic, eqs. (3)-(6), scalar actuator
hysteresis_path  the exact (v, u) path under a sampled input, test inputs
batch          the same map for N independent actuators at once; batch working-point banks
uncertainty    Assumption 2.1: nominal values, bounds, worst-case corners
laws           Lemma 3.1 and Theorem 3.1 (sliding-mode laws), boundary layer, Θ rule
working_point  bounds on v_r^max and v_l^min without measuring u
plants         plant interface, one-link robot (eq. 11), mass-spring-damper, RK4 + ZOH
baseline       PD and classic SMC laws that ignore the hysteresis (for comparison)
simulate       offline sampled closed loop
batch_law      the laws of N loops in one pass (same arithmetic as laws, baseline)
batch_sim      N closed loops advanced together, each equal to simulate
metrics        settling time, errors, chattering, effort, loop-interior use, segments
"""
