"""Drop campaigns on Dask: parameter studies, ensembles and full coast-downs (``amb-campaign``).

    spec.py      the YAML study spec, checked whole before anything runs (SpecError, exit 2)
    sampling.py  full-factorial grids, random and Latin-hypercube samples of ranges
    task.py      the pure task run on a worker: (parameters, catcher, seed, duration) -> one row
    store.py     the results directory: one parquet part per finished drop, compaction, status
    engine.py    dask.distributed: a LocalCluster of single-threaded workers or a user's scheduler
    ensemble.py  seed ensembles for ``amb-drop --ensemble`` / ``--report`` on the same engine
    report.py    ``amb-campaign report``: Markdown, figures, bootstrap intervals, sensitivities
    cli.py       ``amb-campaign run | report | status``

Only this subpackage imports dask and pyarrow; ``import amb_plant`` does not.
"""
