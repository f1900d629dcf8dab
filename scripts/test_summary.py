"""
Sum the JUnit results of one test run over all packages and print `N passed, N failed`.

colcon's own summary line is not a test-runner line, and its counts mix packages; this reads
every result file the run wrote (ament_python's pytest.xml, ament_cmake's test_results/) and
prints one line per suite, the failures by name, and the closing total. Exit 1 on any failure
or error, or when no test ran at all.
"""

import pathlib
import sys
import xml.etree.ElementTree as ElementTree


def _cases(path: pathlib.Path):
    try:
        root = ElementTree.parse(path).getroot()
    except ElementTree.ParseError as error:
        yield ('<unreadable>', str(path), 'error', str(error))
        return
    for case in root.iter('testcase'):
        outcome = 'passed'
        for child in case:
            if child.tag in ('failure', 'error'):
                outcome = 'failed'
            elif child.tag == 'skipped' and outcome == 'passed':
                outcome = 'skipped'
        yield (case.get('classname', ''), case.get('name', ''), outcome, '')


def main(build: pathlib.Path) -> int:
    files = sorted(set(build.glob('*/pytest.xml')) | set(build.glob('*/test_results/**/*.xml')))
    totals = {'passed': 0, 'failed': 0, 'skipped': 0}
    failures = []
    for path in files:
        counts = {'passed': 0, 'failed': 0, 'skipped': 0}
        for classname, name, outcome, detail in _cases(path):
            key = 'failed' if outcome == 'error' else outcome
            counts[key] += 1
            if key == 'failed':
                failures.append(f'{path.parent.name}: {classname}.{name} {detail}'.rstrip())
        for key in totals:
            totals[key] += counts[key]
        suite = path.relative_to(build).parts[0]
        print(f"  {suite:<28} {counts['passed']:5d} passed {counts['failed']:4d} failed "
              f"{counts['skipped']:4d} skipped")
    for line in failures:
        print(f'  FAILED {line}')
    line = f"{totals['passed']} passed, {totals['failed']} failed"
    if totals['skipped']:
        line += f", {totals['skipped']} skipped"
    print(line)
    if totals['passed'] + totals['failed'] == 0:
        print('no test ran', file=sys.stderr)
        return 1
    return 1 if totals['failed'] else 0


if __name__ == '__main__':
    sys.exit(main(pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else 'build')))
