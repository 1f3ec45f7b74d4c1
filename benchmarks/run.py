"""Run every ``benchmarks/bench_*.py`` (each has a ``main()`` that prints its figures).

Each figure is a median over repeats, printed next to a peer measured in the same run,
because this machine is shared and noisy. ``make bench`` calls this script.
"""

import importlib.util
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv=None):
    names = (argv if argv is not None else sys.argv[1:]) or None
    for path in sorted(HERE.glob("bench_*.py")):
        if names and path.stem not in names and path.stem.removeprefix("bench_") not in names:
            continue
        print(f"== {path.stem}", flush=True)
        spec = importlib.util.spec_from_file_location(path.stem, path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        mod.main()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
