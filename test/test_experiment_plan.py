"""The sweep plan: paired, stable seeds, the older rule kept, clear errors for bad input."""

import argparse

import numpy as np
import pytest

from raed_ros import paper
from raed_ros.experiment import plan, sweep


def test_every_run_has_its_own_name_and_seeds_are_paired_across_levels_and_methods():
    jobs = []
    for scenario in paper.SCENARIOS:
        jobs += plan.make_plan(scenario, paper.METHODS, plan.DEFAULT_LEVELS, plan.DEFAULT_REPS)
    per_scenario = len(paper.METHODS) * len(plan.DEFAULT_LEVELS) * plan.DEFAULT_REPS
    assert len(jobs) == 2 * per_scenario
    first = jobs[:per_scenario]
    assert len({j.name for j in first}) == per_scenario
    # One seed per repetition, the same for every method at every level.
    assert plan.is_paired(first) and plan.is_paired_across_methods(first)
    assert {j.rep: j.seed for j in first} == {rep: rep for rep in range(plan.DEFAULT_REPS)}
    for job in first:
        assert job.seed == plan.seed_for(job.method, 0.0, job.rep) == job.rep
    assert plan.seed_for('ae', 1.0, 3) == plan.seed_for('raed', 0.0, 3) == 3


def test_the_older_per_method_rule_keeps_its_seeds():
    # Sweeps made before the paired rule: AE's reps 0-4, RAED's 100-104, paired across
    # levels only; --base-seed adds to either rule.
    jobs = plan.make_plan('air_hockey', ('ae', 'raed'), (0.0, 1.0), 5, base_seed=2,
                          seed_rule=plan.LEGACY_SEED_RULE)
    seeds = {(j.method, j.rep): j.seed for j in jobs}
    assert [seeds[('ae', r)] for r in range(5)] == [2, 3, 4, 5, 6]
    assert [seeds[('raed', r)] for r in range(5)] == [102, 103, 104, 105, 106]
    assert plan.is_paired(jobs) and not plan.is_paired_across_methods(jobs)
    assert plan.seed_for('raed', 0.5, 1, rule=plan.LEGACY_SEED_RULE) == 1 + plan.MAX_REPS
    with pytest.raises(ValueError, match='seed rule: unknown'):
        plan.seed_for('ae', 0.5, 1, rule='per-level')


def test_paired_runs_share_population_and_variation_but_not_distractions():
    # Same seed at p = 0.25 and p = 1: the same controllers are asked for (initial
    # population, variation), the distraction draws differ by p: at 0.25 a subset
    # of the episodes distracted at 1, each with the same draw where both have one.
    from raed_ros.aurora import Aurora, AuroraConfig
    from raed_ros.cell import draw_distraction
    seed = plan.seed_for('ae', 0.25, 2)
    assert seed == plan.seed_for('ae', 1.0, 2)
    config = AuroraConfig(batch_size=16)
    batches = [Aurora('air_hockey', 'ae', seed=seed, config=config).ask() for _ in range(2)]
    assert np.array_equal(batches[0].controllers, batches[1].controllers)
    ids = range(400)
    low = [draw_distraction('air_hockey', 0.25, seed, i) for i in ids]
    high = [draw_distraction('air_hockey', 1.0, seed, i) for i in ids]
    assert all(h is not None for h in high)
    assert 50 < sum(d is not None for d in low) < 150
    assert all(d is None or d == h for d, h in zip(low, high))


def test_seed_does_not_depend_on_the_rest_of_the_sweep():
    small = plan.make_plan('air_hockey', ('raed',), (1.0,), 2, base_seed=7)
    large = plan.make_plan('air_hockey', ('ae', 'raed', 'raed-lin'), plan.DEFAULT_LEVELS, 5,
                           base_seed=7)
    by_name = {j.name: j.seed for j in large}
    assert all(by_name[j.name] == j.seed for j in small)
    assert small[0].seed == plan.seed_for('raed', 1.0, 0, base_seed=7) == 7
    assert plan.seed_for('raed', 1.0, 0, base_seed=8) == small[0].seed + 1


def test_plan_is_repetition_major():
    jobs = plan.make_plan('object_arrangement', ('ae', 'raed'), (0.0, 1.0), 2)
    assert [j.rep for j in jobs] == [0, 0, 0, 0, 1, 1, 1, 1]
    cells = {('ae', 0.0), ('ae', 1.0), ('raed', 0.0), ('raed', 1.0)}
    assert {(j.method, j.level) for j in jobs[:4]} == cells


def test_levels_are_parsed_sorted_and_checked():
    assert plan.parse_levels('1, 0,0.25') == (0.0, 0.25, 1.0)
    for bad, message in (('0,1.5', 'outside'), ('-0.1', 'outside'), ('0,x', 'not a number'),
                         ('0.5,0.5', 'repeat'), ('', 'at least one')):
        with pytest.raises(ValueError, match=message):
            plan.parse_levels(bad)


def test_methods_are_checked():
    assert plan.parse_methods('ae,raed-kl') == ('ae', 'raed-kl')
    with pytest.raises(ValueError, match='unknown vae'):
        plan.parse_methods('ae,vae')
    with pytest.raises(ValueError, match='twice'):
        plan.parse_methods('ae,ae')
    with pytest.raises(ValueError, match='reps'):
        plan.make_plan('air_hockey', ('ae',), (0.0,), 0)
    with pytest.raises(ValueError, match='scenario'):
        plan.make_plan('pong', ('ae',), (0.0,), 1)


def _parse(argv):
    parser = argparse.ArgumentParser()
    sweep.add_arguments(parser)
    return parser.parse_args(argv)


@pytest.mark.parametrize('argv, message', [
    (['--methods', 'ae,dqn'], 'unknown dqn'),
    (['--stochasticity', '0,2'], 'outside'),
    (['--jobs', '0'], 'jobs'),
    (['--set', 'seed=3'], 'set by the sweep'),
    (['--set', 'aurora.iterations'], 'KEY=VALUE'),
])
def test_cli_rejects_bad_input_with_a_clear_error(tmp_path, capsys, argv, message):
    args = _parse(['--scenario', 'air_hockey', '--out', str(tmp_path / 'sweep')] + argv)
    assert sweep.main(args) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / 'sweep' / 'runs').exists()


def test_graph_runs_get_their_own_namespace_and_log_dir(tmp_path):
    config = tmp_path / 'tiny.yaml'
    config.write_text('/**:\n  ros__parameters:\n    aurora:\n      iterations: 3\n')
    args = _parse(['--scenario', 'air_hockey', '--config', str(config), '--methods',
                   'ae,raed-lin', '--stochasticity', '0.5', '--reps', '1', '--out',
                   str(tmp_path / 'out'), '--via', 'graph', '--jobs', '1'])
    jobs, tasks, skipped, _, threads = sweep.build_tasks(args)
    assert skipped == 0 and [t.name for t in tasks] == [j.name for j in jobs]
    command = tasks[1].command
    assert command[command.index('--namespace') + 1] == '/sweep_raed_lin_p0_500_rep0'
    assert command[1:4] == ['-m', 'raed_ros.cli', 'cell']
    assert tasks[1].env['ROS_LOG_DIR'].endswith('raed-lin_p0.500_rep0')
    assert tasks[1].env['OMP_NUM_THREADS'] == str(threads)
    written = (tmp_path / 'out' / 'configs' / 'raed-lin_p0.500_rep0.yaml').read_text()
    assert 'method: raed-lin' in written and f'seed: {jobs[1].seed}' in written


def _seed_args(out, config, methods='ae,raed', extra=()):
    return _parse(['--scenario', 'air_hockey', '--config', str(config), '--methods', methods,
                   '--stochasticity', '0,1', '--reps', '2', '--out', str(out), '--jobs', '1',
                   *extra])


def _config_seed(out, name):
    line = next(line for line in (out / 'configs' / f'{name}.yaml').read_text().splitlines()
                if line.strip().startswith('seed:'))
    return int(line.split(':')[1])


def test_a_new_sweep_records_the_paired_rule_and_an_older_one_keeps_its_seeds(tmp_path):
    import json
    config = tmp_path / 'tiny.yaml'
    config.write_text('/**:\n  ros__parameters:\n    aurora:\n      iterations: 3\n')
    # A new folder: paired seeds, the rule recorded before any config is written; a
    # dry run records nothing.
    new = tmp_path / 'new'
    jobs, *_ = sweep.build_tasks(_seed_args(new, config, extra=('--dry-run',)))
    assert not new.exists() and {j.seed for j in jobs} == {0, 1}
    jobs, *_ = sweep.build_tasks(_seed_args(new, config))
    recorded = json.loads((new / 'sweep.json').read_text())
    assert recorded == {'sessions': [], 'seed_rule': 'paired'}
    assert _config_seed(new, 'raed_p1.000_rep1') == _config_seed(new, 'ae_p0.000_rep1') == 1
    # Widened later by a method: still paired.
    jobs, *_ = sweep.build_tasks(_seed_args(new, config, 'ae,raed,raed-lin'))
    assert plan.is_paired_across_methods(jobs)
    # A folder made by the older code: configs (per-method seeds), a sweep.json of
    # sessions only. Resuming it keeps its seeds and records its rule.
    old = tmp_path / 'old'
    legacy = plan.make_plan('air_hockey', ('ae', 'raed'), (0.0, 1.0), 2,
                            seed_rule=plan.LEGACY_SEED_RULE)
    from raed_ros.experiment import runs
    for job in legacy[:3]:  # an interrupted sweep: not every config written yet
        runs.write_config(runs.job_config(job, config, {}), old / 'configs' / f'{job.name}.yaml')
    (old / 'sweep.json').write_text(json.dumps({'sessions': []}))
    assert sweep.seed_rule(old) == plan.LEGACY_SEED_RULE
    jobs, tasks, *_ = sweep.build_tasks(_seed_args(old, config))
    assert {j.name: j.seed for j in jobs} == {j.name: j.seed for j in legacy}
    assert _config_seed(old, 'raed_p1.000_rep1') == 101 and len(tasks) == 8
    assert json.loads((old / 'sweep.json').read_text())['seed_rule'] == 'per-method'
    # Runs without configs tell it as well; an unknown recorded rule is refused.
    bare = tmp_path / 'bare'
    (bare / 'runs' / 'ae_p0.000_rep0').mkdir(parents=True)
    assert sweep.seed_rule(bare) == plan.LEGACY_SEED_RULE
    assert sweep.seed_rule(tmp_path / 'none') == plan.SEED_RULE
    (bare / 'sweep.json').write_text(json.dumps({'sessions': [], 'seed_rule': 'per-level'}))
    with pytest.raises(ValueError, match="unknown seed_rule 'per-level'"):
        sweep.seed_rule(bare)


def test_a_config_that_would_get_another_seed_is_refused_not_rerun(tmp_path):
    import json
    config = tmp_path / 'tiny.yaml'
    config.write_text('/**:\n  ros__parameters:\n    aurora:\n      iterations: 3\n')
    out = tmp_path / 'out'
    sweep.build_tasks(_seed_args(out, config))
    # Someone edits the recorded rule: the configs written under the other one stand.
    (out / 'sweep.json').write_text(json.dumps({'sessions': [], 'seed_rule': 'per-method'}))
    with pytest.raises(ValueError, match=r'other settings \(seed\)'):
        sweep.build_tasks(_seed_args(out, config))
