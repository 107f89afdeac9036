"""ROS-free numerical core (numpy, numba).

Modules
-------
hysteresis           extended hysteresis characteristic, eqs. (3)-(6), scalar actuator
kernels              each formula once, compiled: the hysteresis move (eqs. 4-6)
hysteresis_path      the exact (v, u) path under a sampled input, test inputs
batch                the same map for N independent actuators at once; working-point banks
uncertainty          Assumption 2.1: nominal values, bounds, worst-case corners
laws                 Lemma 3.1 and Theorem 3.1 (sliding-mode laws), boundary layer, Θ rule
working_point        the working-point estimators (v_r^max, v_l^min without measuring u)
working_point_bound  the default estimator: a bound over the whole box
plants/              plant interface and registry, one file a model (eq. 11 robot, ...), RK4
baseline             PD and classic SMC laws that ignore the hysteresis (for comparison)
control_step         one control sample (hold, guards, retune) for node and simulator alike
simulate             offline sampled closed loop
batch_law            the laws of N loops in one pass (same arithmetic as laws, baseline)
batch_kernels        compiled loop forms of the batch simulator's hot parts (numba)
batch_sim            N closed loops advanced together, each equal to simulate
metrics              settling time, errors, chattering, effort, loop-interior use, segments
excitation           an input that visits every line of the characteristic (identification)
identify             the ten hysteresis parameters, and a guaranteed box, from (v_k, u_k)
identify_path        the exact map (eqs. 4-6) over a whole input record, vectorised
identify_box         set-membership bounds of a line from samples with a bounded error
"""
