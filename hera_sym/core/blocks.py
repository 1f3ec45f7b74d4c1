"""Generated blocks of a text file (the documentation's measured tables): a block is everything from
its start marker to its end marker, both included; a generator renders the block whole and
:func:`replace_block` puts it in place, so a test can compare the file with the measured
figures and ``make blocks`` can rewrite them."""

from __future__ import annotations

import argparse

from hera_sym.core.outputs import write_text_whole


def block_span(text, markers):
    """``(start, end)`` of the one block delimited by ``markers`` (start, end) in ``text``;
    ValueError unless each marker occurs exactly once, the start first."""
    first, last = markers
    if text.count(first) != 1 or text.count(last) != 1:
        raise ValueError(f"expected one block between {first!r} and {last!r}")
    start, end = text.index(first), text.index(last) + len(last)
    if end < start:
        raise ValueError(f"the end marker {last!r} comes before the start")
    return start, end


def replace_block(text, block, markers):
    """``text`` with its block between ``markers`` replaced by ``block`` (which carries the
    markers itself)."""
    start, end = block_span(text, markers)
    return text[:start] + block + text[end:]


def rewrite_block(path, block, markers):
    """Rewrite the block of the file ``path``; the file is replaced whole."""
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    write_text_whole(path, replace_block(text, block, markers))


def blocks_main(prog, make, argv=None):
    """The command line of a block generator (``python -m <prog>``): ``make()`` returns
    ``[(block, markers), ...]``; prints the blocks, or with ``--write FILE`` rewrites them in
    FILE. Returns the exit status."""
    ap = argparse.ArgumentParser(prog=f"python -m {prog}")
    ap.add_argument("--write", metavar="PAGE", help="rewrite the blocks in this file")
    args = ap.parse_args(argv)
    blocks = make()
    for block, markers in blocks:
        if args.write:
            if markers is not None:
                rewrite_block(args.write, block, markers)
        else:
            print(block, end="\n\n")
    return 0
