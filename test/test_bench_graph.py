"""raed bench graph's host-steal reading: the figure that says the host slowed a run."""

import os

import pytest

from raed_ros.bench import graph


def test_steal_is_the_eighth_counter_of_the_cpu_line_in_seconds(tmp_path):
    tick = os.sysconf('SC_CLK_TCK')
    stat = tmp_path / 'stat'
    stat.write_text(f'cpu  2764957 123136 251462 1262034 5464 0 4609 {3 * tick} 0 0\n'
                    'cpu0 1 2 3 4 5 6 7 8 0 0\n')
    assert graph.machine_steal_s(stat) == 3.0
    # Idle is the idle and iowait counters together.
    assert graph.machine_cpu_seconds(stat) == {'idle': (1262034 + 5464) / tick, 'steal': 3.0}


def test_no_steal_counter_reads_as_none(tmp_path):
    short = tmp_path / 'short'
    short.write_text('cpu  1 2 3 4\n')
    other = tmp_path / 'other'
    other.write_text('intr 1 2 3 4 5 6 7 8 9\n')
    assert graph.machine_steal_s(short) is None
    assert graph.machine_steal_s(other) is None
    assert graph.machine_steal_s(tmp_path / 'missing') is None
    assert graph.machine_cpu_seconds(short) is None


def test_this_machine_counts_steal_forward():
    first = graph.machine_steal_s()
    if first is None:
        pytest.skip('this kernel has no steal counter in /proc/stat (the lines say null)')
    assert first >= 0.0
    assert graph.machine_steal_s() >= first
