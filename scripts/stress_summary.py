"""Print the failures per test of several pytest JUnit XML reports (``stress_tests.sh``)."""

import sys
import xml.etree.ElementTree as ElementTree
from collections import Counter


def main(paths):
    """Tabulate every test of ``paths``: rounds run, failed (or errored), skipped."""
    runs, failures, skips = Counter(), Counter(), Counter()
    for path in paths:
        for case in ElementTree.parse(path).getroot().iter('testcase'):
            name = f'{case.get("classname")}::{case.get("name")}'
            runs[name] += 1
            if case.find('failure') is not None or case.find('error') is not None:
                failures[name] += 1
            elif case.find('skipped') is not None:
                skips[name] += 1
    width = max((len(n) for n in runs), default=10)
    print(f'{"test":{width}s}  rounds  failed  skipped')
    for name in sorted(runs):
        print(f'{name:{width}s}  {runs[name]:6d}  {failures[name]:6d}  {skips[name]:7d}')
    print(f'{len(paths)} rounds, {sum(failures.values())} failures in {len(failures)} tests')
    return 1 if failures else 0


if __name__ == '__main__':
    raise SystemExit(main(sys.argv[1:]))
