"""
From a sweep job to a run: its resolved config, its directory, its state.

A job's RunConfig is the preset (``config/{preset}_{scenario}.yaml``) plus the
sweep's overrides plus the job's own scenario, method, stochasticity and seed.
The resolved config is written to ``OUT/configs/NAME.yaml`` before the run
starts; a later call that would resolve it differently is refused, so one
output directory never mixes runs made with different settings.
"""

import json
import pathlib
import sys

from raed_ros import config as config_io
from raed_ros import run_config as run_config_io

PRESETS = ('cpu', 'paper')
_REPO_CONFIG = pathlib.Path(__file__).resolve().parents[2] / 'config'
_SHARE_CONFIG = pathlib.Path(sys.prefix) / 'share' / 'raed_ros' / 'config'


def preset_path(scenario, preset):
    """Return ``config/{preset}_{scenario}.yaml`` from the source tree or the install."""
    if preset not in PRESETS:
        raise ValueError(f'--preset: unknown {preset!r}; expected one of {", ".join(PRESETS)}')
    name = f'{preset}_{scenario}.yaml'
    for folder in (_REPO_CONFIG, _SHARE_CONFIG):
        if (folder / name).is_file():
            return folder / name
    raise ValueError(f'--preset: no {name} in {_REPO_CONFIG} or {_SHARE_CONFIG}')


def job_config(job, preset_file, overrides):
    """Return the job's RunConfig; the job's own fields win over any override."""
    flat = dict(overrides)
    flat.update(scenario=job.scenario, method=job.method,
                stochasticity=float(job.level), seed=job.seed)
    return run_config_io.load(preset_file, flat)


def write_config(run_config, path, check_only=False):
    """
    Write the job's config to ``path``, or check it matches the one already there.

    Raises ValueError when an earlier call of the sweep wrote a different config
    for the same run, naming the parameters that differ. ``check_only`` writes
    nothing (a dry run).
    """
    path = pathlib.Path(path)
    text = config_io.parameter_file(run_config.to_parameters())
    if path.is_file():
        before = run_config_io.load(path).to_parameters()
        now = run_config.to_parameters()
        changed = sorted(k for k in set(before) | set(now) if before.get(k) != now.get(k))
        if changed:
            raise ValueError(f'{path} was written by an earlier sweep with other settings '
                             f'({", ".join(changed)}); use another --out')
        return path
    if check_only:
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_suffix('.tmp')
    temporary.write_text(text)
    temporary.replace(path)
    return path


def read_summary(run_dir):
    """Return the run's summary.json as a dict, or None while the run is unfinished."""
    path = pathlib.Path(run_dir) / 'summary.json'
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def has_checkpoint(run_dir):
    """Tell whether an unfinished run left a checkpoint to resume from."""
    return (pathlib.Path(run_dir) / 'checkpoint.pt').is_file()
