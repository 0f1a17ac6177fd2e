"""Run folders: everything one experiment made, in one folder that can be copied whole (rundir.py lists
its files). One module per job, all of it reachable as `runs.NAME`:

    rundir      RunDir: the file names of a run folder, and which evaluation stands for a run
    write       create a run, its one Writer (lock, heartbeat, crashed status), MetricsLog, the
                selection rule (chosen.json)
    read        one run: resolve a name, its config, its RunSummary row, checkpoints, recordings
    listing     every run under a root (sweep trials included), sorted by any column or config key
    query       --where "env=maze and (model.n_layer>=2 or tags=baseline)"
    marks       tags and a note (tags.json)
    comparison  runs side by side: differing config keys, seed groups, each evaluation by suite and prompt
    sweeps      a sweep's trials ranked by the selection rule
    plots       learning curves, overlaid runs, a sweep's parallel coordinates
    export      TensorBoard event files (tensorboardX) and an MLflow file store

    with runs.Writer(runs.create(root, cfg, yaml)) ...         # radt.train, radt.baselines
    rows = runs.where(runs.list_runs("recordings"), "env=maze")  # radt/cli/runs.py, the Runs panel

Nothing here prints: radt/cli/runs.py lays these dicts out for the terminal and the lab's Runs panel
reads them as they are. Every value is plain JSON data (paths as strings, arrays only in `curves`).
"""

from radt.runs.rundir import RunDir, RunError, eval_label, iter_metrics, own_file, read_json
from radt.runs.write import (
    HEARTBEAT_EVERY_S,
    HEARTBEAT_STALE_S,
    MetricsLog,
    RunInUse,
    Writer,
    Cadence,
    beat,
    create,
    finish,
    lock_held,
    lock_holder,
    new_run_name,
    pause_bar,
    run_path,
    select_checkpoint,
    set_status,
    state_of,
    system_figures,
    write_chosen,
)
from radt.runs.read import (
    check_run,
    checkpoints,
    config_defaults,
    eval_results,
    is_run,
    load_config,
    recordings,
    resolve_run,
    summary,
)
from radt.runs.listing import COLUMNS, SORT_ALIASES, field_values, list_runs, resolve_key, sort_runs, sweep_trials
from radt.runs.query import ExprError, parse_where, where
from radt.runs.marks import TAG_PATTERN, note, tag
from radt.runs.comparison import SEED_KEYS, compare, differing_keys, eval_rows, mean_std, run_labels, seed_groups
from radt.runs.sweeps import rank_by_selection, rank_sweep, resolve_sweep
from radt.runs.plots import curves, plot, plot_parallel, smooth_ema
from radt.runs.export import export_mlflow, export_tensorboard
