"""amb-calibrate: which parameter values make the model match a recorded drop or target figures.

    spec.py     the figure names and FitKey: light, for the CLI's input checks before any work
    figures.py  the figures both sides are measured by: amb-analyze's DAQ analysis of a bag's DAQ
                channels (never its truth topics) or of a model drop through the same instruments
    targets.py  SOURCE: a bag directory (its figures) or a YAML of target figures with sigma
    model.py    the dask worker's task: a campaign drop, measured by the DAQ's instrument models
    fit.py      Sobol designs, medians over seeds, response surfaces, chi^2 minimum, bootstrap
    run.py      the rounds on the campaign engine (LocalCluster or --scheduler) and the check
    report.py   DIR/calibration.json, DIR/calibration.md and its figures
    cli.py      the command line

It lives in amb_daq, not amb_plant: it reads bags and uses the DAQ's instruments, and amb_plant
(sim_node) sits below amb_daq (daq_node) in the package graph.
"""
