"""Monte Carlo robustness campaign over the Table 1 uncertainty (``hsv montecarlo``).

A campaign (:class:`CampaignSpec`) is a list of independent closed-loop runs of one scenario:

* ``runs`` random realizations of the time-varying Table 1 process, realization ``i`` with seed
  ``seed + i`` (id ``seed-00042``; ``hsv simulate --scenario X --seed 42`` reproduces it), and
* optionally the 32 constant corners of the Table 1 box (id ``corner-07``; reproduced by
  ``hsv simulate --corner 7``).

Modules, one concern each:

``spec``        what to simulate, run ids, limits (run-count ceiling, thresholds);
``run``         one run (:func:`run_one`, picklable: it runs in whichever process the executor chose);
``storage``     ``<out>/runs/<id>.json`` per run and the byte-reproducible ``<out>/campaign.npz``;
``aggregate``   record validation, percentiles, counts, failing runs, the summary table;
``executors``   one ``concurrent.futures`` path for the local pool and dask (a cluster or a LocalCluster);
``figures``     ``envelope.png`` and ``error_histograms.png``;
``table``       ``runs.csv`` (one row per run), its schema ``runs.schema.json`` and ``runs.parquet``;
``orchestrate`` :func:`run_campaign` (resume, warm-up, progress, ``<out>/timing.json``).

The command line (``hsv montecarlo``) lives in :mod:`hsv_casadi.cli.montecarlo`.
"""
from .aggregate import aggregate, format_summary, percentiles, run_scalars, validate_record
from .executors import check_executor
from .figures import campaign_figures, plot_campaign
from .orchestrate import CampaignOutcome, default_batch, run_campaign, study_campaign
from .run import error_envelopes, run_batch, run_one, warm_up
from .spec import (MAX_RUNS, N_CORNERS, SCALAR_FIELDS, SCALARS, CampaignError, CampaignSpec, WorkerLostError,
                   check_run_count, check_thresholds, corner_id, parse_run_id, seed_id)
from .storage import Campaign, build_campaign_file, check_writable, load_campaign, load_run, run_path, save_run
from .table import read_table, read_timing, table_fields, table_rows, table_schema, write_table

__all__ = ["MAX_RUNS", "N_CORNERS", "SCALARS", "Campaign", "CampaignError", "CampaignOutcome", "CampaignSpec",
           "aggregate", "build_campaign_file", "campaign_figures", "default_batch", "check_executor", "check_run_count",
           "check_thresholds", "check_writable", "corner_id", "error_envelopes", "format_summary", "load_campaign", "load_run",
           "parse_run_id", "percentiles", "plot_campaign", "run_batch", "run_campaign", "study_campaign", "run_one", "run_path", "run_scalars",
           "save_run", "seed_id", "validate_record", "warm_up", "read_table", "read_timing", "table_fields", "table_rows",
           "table_schema", "write_table", "SCALAR_FIELDS", "WorkerLostError"]
