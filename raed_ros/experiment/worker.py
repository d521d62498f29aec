"""
One in-process run of the sweep, in its own process: ``python -m raed_ros.experiment.worker``.

The sweep starts one of these per run so that each run's torch thread count
is set before torch does any work (jobs x threads <= cores) and so that a run
can be stopped (SIGTERM: the runner checkpoints) without stopping the others.
"""

import argparse
import sys


def main(argv=None):
    """Run ``run_inprocess(load(CONFIG), OUT, resume=...)``; return 0 on success."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('config', help='resolved run config (ROS params file)')
    parser.add_argument('out', help='run directory')
    parser.add_argument('--threads', type=int, default=1, help='torch intra-op threads')
    parser.add_argument('--resume', action='store_true', help='continue from checkpoint.pt')
    args = parser.parse_args(argv)

    import torch
    torch.set_num_threads(max(1, args.threads))

    from raed_ros import run_config
    from raed_ros.aurora.runner import run_inprocess
    config = run_config.load(args.config)
    run_inprocess(config, args.out, resume=args.resume, progress=False)
    return 0


if __name__ == '__main__':
    sys.exit(main())
