"""
Tables recorded as JSON lines and regenerated into a page's block.

The learning curve and the no-move training study print one markdown row per
measurement, append each row to a JSON-lines file (``--record FILE``), and
rebuild the table of every recorded row into their block of a page
(``--report FILE --results PAGE``), so docs/RESULTS.md's tables are generated
from committed rows, never pasted.
"""

import json
import pathlib


def add_arguments(parser, block):
    """Add ``--record``, ``--report`` and ``--results`` to a study's parser."""
    parser.add_argument('--record', metavar='FILE',
                        help='also append every row as a JSON line to FILE')
    parser.add_argument('--report', metavar='FILE',
                        help='only rebuild the table of the rows recorded in FILE')
    parser.add_argument('--results', metavar='PAGE',
                        help=f'with --report: splice the table into PAGE\'s "{block}" block '
                        '(default: print it)')


def rebuild(args, block, table):
    """
    Serve ``--report``: return False when it was not given, else True once done.

    ``table`` turns the recorded rows into the markdown table; it is spliced into
    ``--results``'s block ``block``, or printed without ``--results``.
    """
    if not args.report:
        return False
    generated = table(read_rows(args.report))
    if args.results:
        splice_file(args.results, block, generated)
    else:
        print(generated)
    return True


def emit(args, row, table_row):
    """Print a measured row as a table row, and append it to ``--record``'s file."""
    print(table_row(row), flush=True)
    if args.record:
        with open(args.record, 'a') as stream:
            stream.write(json.dumps(row) + '\n')


def parse_epochs(text):
    """Return the sorted distinct cumulative epochs of ``--epochs`` (each at least 1)."""
    epochs = sorted({int(e) for e in text.split(',')})
    if epochs[0] < 1:
        raise ValueError('--epochs: every entry must be >= 1')
    return epochs


def read_rows(path):
    """Return the rows recorded in a JSON-lines file, one per non-blank line."""
    lines = pathlib.Path(path).read_text().splitlines()
    return [json.loads(line) for line in lines if line.strip()]


def splice_file(path, block, generated):
    """Replace the block ``block`` of the page at ``path`` (made when absent) by ``generated``."""
    from raed_ros.experiment import report
    path = pathlib.Path(path)
    old = path.read_text() if path.is_file() else ''
    path.write_text(report.splice(old, block, generated))
