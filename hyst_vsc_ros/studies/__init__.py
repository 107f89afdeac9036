"""Studies over many closed-loop runs, and re-simulations of one log, over :mod:`hyst_vsc_ros.core`.

Modules
-------
montecarlo  seeded Monte Carlo over the uncertainty boxes (``hyst-vsc sweep``)
certify     the robustness certificate over the whole box (``hyst-vsc certify``)
design_map  accuracy against chattering over a (λ, ε) grid (``hyst-vsc design-map``)
chunked     cutting runs into chunks for a mapper (local pool or Dask), with progress
resim       a run log's inputs into a fresh actuator or controller (``hyst-vsc resim``)

A study takes a parameter file as :class:`hyst_vsc_ros.offline.Run` and a batch
simulator such as :func:`hyst_vsc_ros.core.batch_sim.simulate_batch`.
"""
