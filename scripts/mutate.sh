#!/usr/bin/env bash
# Mutation check of hmppi_ros/core: apply deliberate bugs one at a time to a COPY of the
# repository and show which fast (non-ROS) tests catch each. The working tree is never touched.
set -eo pipefail

usage() {
    cat <<'EOF'
usage: scripts/mutate.sh [--list] [--check] [--only ID[,ID...]] [--rev REV] [--src DIR] [--keep]

Mutation check of hmppi_ros/core (docs/testing.md). Each mutation is one small text patch
(old -> new) that must match its file exactly once; a patch that does not match stops the run
with an error, so the table cannot silently report a bug that was never applied.

Without --list/--check: copies the repository (tracked and untracked-but-not-ignored files of
the working tree, or `git archive REV` with --rev) into a temporary folder, runs the selected
fast test files there unmutated (baseline), then once per mutation with the patch applied, and
prints a table mutation -> failing tests (caught) or NOT CAUGHT. Tests already failing in the
baseline are left out of "caught". The run uses the venv's python (.venv, or $HMPPI_VENV) with
the copy first on the path; it checks that the copy's hmppi_ros is the one imported.

  --list        print the mutations (id, file, what, test files) and exit
  --check       only check that every patch applies exactly once to the current source and
                that the mutated file still compiles; no tests run (test/test_mutate.py)
  --only IDS    run only these mutation ids (comma separated)
  --rev REV     test the committed tree REV instead of the working tree
  --src DIR     repository root to read (default: this script's repository)
  --keep        keep the temporary copy and print its path
  -h, --help    this help

Exit status: 0 when every mutation run was caught by at least one test (or --check passed),
1 when one was not caught or a patch did not apply, 2 on bad arguments.
EOF
}

for arg in "$@"; do
    case "$arg" in
        -h|--help) usage; exit 0 ;;
    esac
done

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${HMPPI_VENV:-$root/.venv}"
py="$venv/bin/python"
if [[ ! -x "$py" ]]; then
    py="$(command -v python3)"
fi

exec "$py" - "$root" "$@" <<'PYTHON'
import argparse
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET

# id, file (relative to the repo root), what it breaks, old text, new text, fast test files.
MUTATIONS = [
    dict(id='eq1_sign', file='hmppi_ros/core/computed_torque.py',
         what='eq. 1: sign of the position error flipped (Kp (q - q_d))',
         old='pd = self.kp * (np.asarray(q_des) - q) + self.kd * (np.asarray(qd_des) - qd)',
         new='pd = self.kp * (q - np.asarray(q_des)) + self.kd * (np.asarray(qd_des) - qd)',
         tests=['test/test_computed_torque.py', 'test/test_energy.py']),
    dict(id='no_discount', file='hmppi_ros/core/mppi.py',
         what='eq. 19: discount gamma^h dropped (plain sum over the steps)',
         old='total = costs @ self.gamma if self.gamma is not None else costs.sum(-1)',
         new='total = costs.sum(-1)',
         tests=['test/test_mppi.py', 'test/test_storm.py']),
    dict(id='no_shift', file='hmppi_ros/core/mppi.py',
         what='warm start never shifted by the elapsed time',
         old='op = ts.operator(elapsed)',
         new='op = None',
         tests=['test/test_mppi.py', 'test/test_storm.py', 'test/test_energy.py']),
    dict(id='argmax', file='hmppi_ros/core/mppi.py',
         what='eq. 27: softmax weights replaced by argmax (all weight on the best sample)',
         old='w = torch.softmax(total / self._neg_beta, dim=0)',
         new='w = torch.nn.functional.one_hot(torch.argmin(total), total.shape[0]).to(total)',
         tests=['test/test_mppi.py', 'test/test_storm.py']),
    dict(id='projection_unclamped', file='hmppi_ros/core/costs/energy.py',
         what='eq. 29: segment projection not clipped to [0, ||d_i||]',
         old='t = torch.clamp(a, self._zero, self._len)',
         new='t = a',
         tests=['test/test_energy.py']),
    dict(id='eq26_std_for_var', file='hmppi_ros/core/mppi.py',
         what='eq. 26: the old std blended where the old variance belongs',
         old='var = (1.0 - self.alpha_sigma) * self.std * self.std + self.alpha_sigma * var',
         new='var = (1.0 - self.alpha_sigma) * self.std + self.alpha_sigma * var',
         tests=['test/test_mppi.py', 'test/test_storm.py']),
    dict(id='phi_increasing', file='hmppi_ros/core/costs/energy.py',
         what='eq. 30-31: progress values increase along the path (arc length done)',
         old='phi = arc[-1] - arc',
         new='phi = arc',
         tests=['test/test_energy.py']),
    dict(id='eq6_rotation', file='hmppi_ros/core/dynamics.py',
         what='eq. 6: sign of the yaw rotation of the base twist (x += s vy)',
         old='x = torch.cumsum(c * vx - s * vy, dim=-1)',
         new='x = torch.cumsum(c * vx + s * vy, dim=-1)',
         tests=['test/test_dynamics.py']),
]


def parse(argv):
    p = argparse.ArgumentParser(prog='scripts/mutate.sh', add_help=False)
    p.add_argument('--list', action='store_true')
    p.add_argument('--check', action='store_true')
    p.add_argument('--only', default='')
    p.add_argument('--rev', default=None)
    p.add_argument('--src', default=None)
    p.add_argument('--keep', action='store_true')
    try:
        return p.parse_args(argv)
    except SystemExit:
        sys.exit(2)


def patched(text, m):
    """Return the file text with mutation ``m`` applied; raise if it does not match once."""
    n = text.count(m['old'])
    if n != 1:
        raise LookupError(f"mutation {m['id']}: {m['file']} contains the patch text {n} times "
                          f"(must be exactly 1): {m['old']!r}")
    return text.replace(m['old'], m['new'])


def check(src, mutations, quiet=False):
    """Apply every patch in memory and compile the result; return the number that failed."""
    bad = 0
    for m in mutations:
        path = src / m['file']
        try:
            text = path.read_text()
            new = patched(text, m)
            compile(new, str(path), 'exec')
            if not quiet:
                print(f"ok      {m['id']:<22} {m['file']}")
        except (OSError, LookupError, SyntaxError) as e:
            bad += 1
            print(f"FAILED  {m['id']:<22} {e}")
    return bad


def copy_tree(src, dest, rev):
    if rev:
        archive = subprocess.run(['git', '-C', str(src), 'archive', rev], check=True,
                                 stdout=subprocess.PIPE).stdout
        subprocess.run(['tar', '-x', '-C', str(dest)], input=archive, check=True)
        return
    names = subprocess.run(['git', '-C', str(src), 'ls-files', '-z', '--cached', '--others',
                            '--exclude-standard'], check=True,
                           stdout=subprocess.PIPE).stdout.decode().split('\0')
    for name in filter(None, names):
        s = src / name
        if not s.is_file() or s.is_symlink():
            continue                      # deleted in the working tree, or a link
        d = dest / name
        d.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(s, d)


def run_tests(copy, files, env, report):
    """Run pytest on ``files`` in ``copy``; return (failed test ids, seconds, summary line)."""
    xml = copy / report
    cmd = [sys.executable, '-m', 'pytest', '-q', '-m', 'not ros', '-p', 'no:cacheprovider',
           f'--junitxml={xml}', *files]
    t0 = time.monotonic()
    p = subprocess.run(cmd, cwd=copy, env=env, stdin=subprocess.DEVNULL,
                       stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                       timeout=1800)
    dt = time.monotonic() - t0
    lines = [ln for ln in p.stdout.strip().splitlines() if ln.strip()]
    summary = lines[-1] if lines else ''
    if not xml.is_file():
        raise RuntimeError(f'pytest wrote no report (exit {p.returncode}):\n{p.stdout[-3000:]}')
    failed = []
    for case in ET.parse(xml).getroot().iter('testcase'):
        if case.find('failure') is not None or case.find('error') is not None:
            cls = case.get('classname', '')
            name = case.get('name', '')
            failed.append(f"{cls.split('.')[-1]}::{name}" if cls else name)
    xml.unlink()
    if p.returncode not in (0, 1):
        raise RuntimeError(f'pytest exit {p.returncode} (not a test failure):\n'
                           f'{p.stdout[-3000:]}')
    return failed, dt, summary


def main():
    root = Path(sys.argv[1])
    args = parse(sys.argv[2:])
    src = Path(args.src).resolve() if args.src else root
    chosen = MUTATIONS
    if args.only:
        ids = [s for s in args.only.split(',') if s]
        unknown = sorted(set(ids) - {m['id'] for m in MUTATIONS})
        if unknown:
            print(f"unknown mutation id(s): {', '.join(unknown)}", file=sys.stderr)
            return 2
        chosen = [m for m in MUTATIONS if m['id'] in ids]
    if args.list:
        for m in chosen:
            print(f"{m['id']:<22} {m['file']}\n    {m['what']}\n    "
                  f"tests: {' '.join(m['tests'])}")
        return 0
    if args.check:
        bad = check(src, chosen)
        print(f'{len(chosen) - bad} of {len(chosen)} patches apply exactly once')
        return 1 if bad else 0
    if not args.rev and check(src, chosen, quiet=True):
        print('a patch does not apply to the source: fix scripts/mutate.sh first',
              file=sys.stderr)
        return 1

    copy = Path(tempfile.mkdtemp(prefix='hmppi_mutate.'))
    try:
        copy_tree(src, copy, args.rev)
        env = {k: v for k, v in os.environ.items()
               if k not in ('AMENT_PREFIX_PATH', 'PYTHONPATH')}
        env.update(PYTHONPATH=str(copy), PYTHONDONTWRITEBYTECODE='1', OMP_NUM_THREADS='1',
                   PYTHONHASHSEED='0', MPLBACKEND='Agg',
                   ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        where = subprocess.run([sys.executable, '-c',
                                'import hmppi_ros; print(hmppi_ros.__file__)'],
                               cwd=copy, env=env, stdout=subprocess.PIPE, text=True,
                               check=True).stdout.strip()
        if not Path(where).resolve().is_relative_to(copy.resolve()):
            print(f'the copy does not import its own hmppi_ros ({where}): refusing to run',
                  file=sys.stderr)
            return 1
        if check(copy, chosen, quiet=True):
            print(f"a patch does not apply to the copied tree ({args.rev or 'working tree'})",
                  file=sys.stderr)
            return 1
        files = sorted({f for m in chosen for f in m['tests']})
        print(f"copy: {copy} ({args.rev or 'working tree'}); baseline: {' '.join(files)}",
              flush=True)
        base_failed, dt, summary = run_tests(copy, files, env, 'baseline.xml')
        print(f'baseline: {summary} ({dt:.0f} s)', flush=True)
        if base_failed:
            print('  already failing (left out of "caught"):')
            for t in base_failed:
                print(f'    {t}')
        rows = []
        for m in chosen:
            path = copy / m['file']
            original = path.read_text()
            path.write_text(patched(original, m))
            try:
                failed, dt, summary = run_tests(copy, m['tests'], env, f"{m['id']}.xml")
            finally:
                path.write_text(original)
            caught = [t for t in failed if t not in base_failed]
            rows.append((m, caught, dt))
            verdict = f'caught by {len(caught)}' if caught else 'NOT CAUGHT'
            print(f"{m['id']:<22} {verdict} ({dt:.0f} s; {summary})", flush=True)
        print()
        print('| mutation | what | test files run | caught by (failing tests) |')
        print('|---|---|---|---|')
        missed = 0
        for m, caught, dt in rows:
            files = ', '.join(Path(f).name for f in m['tests'])
            if caught:
                shown = '<br>'.join(caught[:6]) + (
                    f'<br>... {len(caught) - 6} more' if len(caught) > 6 else '')
            else:
                shown = '**NOT CAUGHT**'
                missed += 1
            print(f"| `{m['id']}` | {m['what']} | {files} | {shown} |")
        print()
        print(f'{len(rows) - missed} of {len(rows)} mutations caught by at least one fast test')
        return 1 if missed else 0
    finally:
        if args.keep:
            print(f'kept {copy}')
        else:
            shutil.rmtree(copy, ignore_errors=True)


sys.exit(main())
PYTHON
