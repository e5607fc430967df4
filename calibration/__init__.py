"""Calibration: sample driver parameters -> simulate -> score with SLE -> classify -> presets.

The paper's way to its Table 3 ("we iteratively simulate the parameters ... classify the
behaviors, mapping parameters to behaviors"), as a tool for any scenario:

- ``calibration.space``: the parameter space (ranges and fixed values of ``DriverParams``
  fields, from TOML or flags) and the samplers grid / random / lhs / sobol;
- ``calibration.protocol``: how one sample is simulated and scored (probe HVs among moderate
  background traffic; SLE per probe from ``centrality.style_estimates``; the macroscopic
  figures), and why;
- ``calibration.classifier``: two axes, each a score from standardised log(1 + figure) with class
  boundaries between its anchors: longitudinal (SLE_l, SLE_o), lateral (lane changes, tight
  cut-ins, imposed braking: ``centrality.lateral``); the single label is their combination;
- ``calibration.anchors``: the sweep's anchor rows (the paper presets and the two axes' anchors);
- ``calibration.sweep``: the executor (process pool or Ray), resumable into one directory;
- ``calibration.fit``: the fit, the representative presets and their validation;
- ``calibration.figures`` / ``calibration.summary``: figures/ and summary.md;
- ``calibration.classify``: classify any parameter set with a presets file's classifier.

Command line: ``socialdrive calibrate --scenario merge --samples 1000 --seeds 3 --workers 2
--out DIR`` and ``socialdrive classify --params '{"time_headway": 0.5}' --scenario merge --json``.
The shipped ``calibration/presets/merge.json`` / ``exit.json`` are the results of that default sweep.
"""
