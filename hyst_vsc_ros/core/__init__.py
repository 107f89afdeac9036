"""ROS-free numerical core (numpy, numba).

Modules
-------
hysteresis           extended hysteresis characteristic, eqs. (3)-(6), scalar actuator
kernels              the ``jit`` wrapper (its cache), the hysteresis move: compiled once
hysteresis_path      the exact (v, u) path under a sampled input, test inputs
batch                the same map for N independent actuators at once; working-point banks
uncertainty          Assumption 2.1: nominal values, bounds, worst-case corners
laws                 Lemma 3.1 and Theorem 3.1 (sliding-mode laws, one compiled decide)
working_point        the working-point estimators (v_r^max, v_l^min without measuring u)
working_point_bound  the default estimator: a bound over the whole box
plants/              plant interface, registry, one file a model (its kernels), the RK4
baseline             PD and classic SMC laws that ignore the hysteresis (for comparison)
control_step         one control sample (hold, guards, retune) for node and simulator alike
closed_loop          the whole closed-loop run compiled, for N runs
simulate             offline sampled closed loop (compiled; custom objects in Python)
batch_sim            N closed loops at once (the compiled loop), each equal to simulate
metrics              settling time, errors, chattering, effort, loop-interior use, segments
excitation           an input that visits every line of the characteristic (identification)
identify             the ten hysteresis parameters, and a guaranteed box, from (v_k, u_k)
identify_path        the exact map (eqs. 4-6) over a whole input record, vectorised
identify_box         set-membership bounds of a line from samples with a bounded error
identify_plant       a plant's parameters, and a guaranteed box, from (t_k, x_k, u_k)
identify_plant_excitation  a plant record that excites every parameter (tests, docs)
"""
