"""
One in-process run of the sweep, in its own process: ``python -m raed_ros.experiment.worker``.

The sweep starts one of these per run so that each run's torch thread count
is set before torch does any work (jobs x threads <= cores) and so that a run
can be stopped (SIGTERM: the runner checkpoints) without stopping the others.
"""

import argparse


def main(argv=None):
    """Run ``run_inprocess(load(CONFIG), OUT)``, resuming when it can; 0 on success."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('config', help='resolved run config (ROS params file)')
    parser.add_argument('out', help='run directory')
    parser.add_argument('--threads', type=int, default=1, help='torch intra-op threads')
    # The sweep says when it resumes, for the log; run_inprocess(resume=True) starts
    # afresh when there is no checkpoint, so a run killed before its first one restarts.
    parser.add_argument('--resume', action='store_true', help='continue from checkpoint.pt')
    args = parser.parse_args(argv)
    # SIGTERM when the sweep dies: this run checkpoints and stops with it.
    from raed_ros import lifeline
    parent = lifeline.expected_parent()
    if parent is not None:
        lifeline.die_with_parent(parent)

    import torch
    torch.set_num_threads(max(1, args.threads))

    from raed_ros import run_config
    from raed_ros.aurora.runner import Interrupted, run_inprocess
    config = run_config.load(args.config)
    print(f'worker: {"resuming" if args.resume else "starting"} {args.out}', flush=True)
    try:
        summary = run_inprocess(config, args.out, resume=True, progress=True)
    except Interrupted as stop:
        print(f'worker: {stop}; checkpoint written, the sweep resumes it', flush=True)
        return 128 + stop.signum
    print(f'worker: done, {summary["collection_size"]} controllers, '
          f'{summary["wall_s"]:.1f} s', flush=True)
    return 0


if __name__ == '__main__':
    # The run's files are written when main returns: exit without the slow teardown.
    from raed_ros import lifeline
    lifeline.exit_now(main())
