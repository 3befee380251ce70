"""The planner on one host, the simulator and the controller on another, over UDP.

On one machine, two Linux network namespaces joined by a veth pair behave as two hosts for DDS
(each has its own interfaces, routes and UDP ports; they share only the kernel, its clock and
``/dev/shm``). This tool:

1. creates namespaces ``<prefix>_<pid>_a`` (the planner "host", ``10.200.0.1/24``) and
   ``<prefix>_<pid>_b`` (the robot "host": sim and controller, ``10.200.0.2/24``), joined by a
   veth pair, with ``lo`` up and a multicast route on the veth;
2. runs ``hmppi_planner`` in A and ``hmppi_sim`` + ``hmppi_controller`` in B, each with
   ``--ros-args --params-file config/fixed_base.yaml``, all in one ``ROS_DOMAIN_ID``;
   discovery sees only that link: ``subnet`` (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``,
   multicast on the veth, the only interface besides ``lo``) or ``static``
   (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` plus ``ROS_STATIC_PEERS`` = the other host's
   address: unicast discovery, no multicast at all). Fast DDS's shared-memory transport is
   switched off (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``): namespaces do not separate
   ``/dev/shm``, so it would otherwise carry the data around the link;
3. runs a probe (a small rclpy node) in each namespace that stamps the local arrival of every
   ``reference_trajectory`` (planner -> controller, A -> B) and ``ee_pose`` (sim -> planner,
   B -> A) message with ``CLOCK_MONOTONIC``, which both namespaces share, and follows
   ``/diagnostics``;
4. waits until the planner reports ``goal_reached`` (seen by the probe in B, so over the
   link), measures ``--measure`` seconds more, and stops everything: nodes, probes and
   namespaces go on every exit path (``finally``, SIGINT, SIGTERM, SIGHUP), and namespaces
   left by a killed run are removed at the next start.

Latency figures, from the probes (pairing one message's two arrivals by its header stamp):

- ``reference_added_ms``: arrival in B minus arrival in A of the same reference, i.e. what
  the link adds over a local subscriber next to the planner;
- ``ee_pose_added_ms``: the same for the simulator's 100 Hz ``ee_pose`` in the other
  direction (``joint_states`` and ``/clock`` take that path to the planner too);
- ``reference_age_ms``: arrival in B minus the reference's header stamp (the sim time of the
  joint state it was planned from), with sim time mapped to ``CLOCK_MONOTONIC`` by B's local
  ``ee_pose`` arrivals: state -> planner -> reference at the controller, end to end.
  ``--layout single`` runs all three nodes in B (the probes stay) for the same-host baseline.

Only addresses on the veth inside the two namespaces are used. Needs root (or CAP_NET_ADMIN and
CAP_SYS_ADMIN) for ``ip netns``; without it the tool exits 77 with the reason. Usage::

    python -m hmppi_ros.tools.two_hosts [--discovery subnet|static] [--layout split|single]
        [--timeout S] [--measure S] [--json FILE] [--log-dir DIR] [--set NODE:NAME:=VALUE]
    scripts/two_hosts.sh ...        (the same, with the venv set up)

Exit status: 0 goal reached, 2 not within ``--timeout``, 3 a node died, 77 skipped (no
``ip netns``), 1 any other failure.
"""

import argparse
import json
import os
from pathlib import Path
import re
import select
import shutil
import signal
import subprocess
import sys
import time

import numpy as np

EXIT_OK, EXIT_FAIL, EXIT_TIMEOUT, EXIT_CRASH, EXIT_SKIP = 0, 1, 2, 3, 77
PREFIX = 'hmppi2h'
SUBNET = '10.200.0.'
ADDR = {'a': SUBNET + '1', 'b': SUBNET + '2'}
VETH = {'a': 'veth_a', 'b': 'veth_b'}
NODES = {'sim': 'hmppi_ros.ros.sim_node', 'planner': 'hmppi_ros.ros.planner_node',
         'controller': 'hmppi_ros.ros.controller_node'}
LAYOUTS = {'split': {'sim': 'b', 'controller': 'b', 'planner': 'a'},
           'single': {'sim': 'b', 'controller': 'b', 'planner': 'b'}}
DEFAULT_DOMAIN = 42
PLANNER_STATUS = 'hmppi_planner: planning'
CONTROLLER_STATUS = 'hmppi_controller: control'
SIM_STATUS_PREFIX = 'hmppi_sim'
ROOT = Path(__file__).resolve().parents[2]
MODULE = 'hmppi_ros.tools.two_hosts'


class Skip(Exception):
    """This machine cannot make network namespaces (not root, or a sandbox forbids it)."""


# --------------------------------------------------------------------------------------------
# Pure helpers (unit tested without root).

def dds_env(domain_id, discovery, peer, base=None):
    """Return the environment of a process on one "host".

    :param domain_id: ROS_DOMAIN_ID, the same on both hosts
    :param discovery: ``subnet`` (multicast on the link) or ``static`` (unicast to ``peer``)
    :param peer: the other host's address (used by ``static``)
    :param base: starting environment (default ``os.environ``)
    """
    env = dict(os.environ if base is None else base)
    for key in ('ROS_STATIC_PEERS', 'ROS_LOCALHOST_ONLY', 'FASTRTPS_DEFAULT_PROFILES_FILE',
                'FASTDDS_DEFAULT_PROFILES_FILE'):
        env.pop(key, None)
    env['ROS_DOMAIN_ID'] = str(int(domain_id))
    if discovery == 'subnet':
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    elif discovery == 'static':
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        env['ROS_STATIC_PEERS'] = peer
    else:
        raise ValueError(f'discovery must be subnet or static, got {discovery!r}')
    # /dev/shm is shared by the namespaces: without this, Fast DDS would use shared memory
    # between them and the veth would carry nothing but discovery.
    env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    env['OMP_NUM_THREADS'] = '1'
    env['PYTHONUNBUFFERED'] = '1'
    return env


def namespace_names(pid):
    """Return ``{'a': name, 'b': name}`` of the namespaces of run ``pid``.

    :param pid: the tool's process id
    """
    return {h: f'{PREFIX}_{int(pid)}_{h}' for h in ('a', 'b')}


def stale_namespaces(listing, alive):
    """Return the namespaces of this tool whose run is gone.

    :param listing: output of ``ip netns list``
    :param alive: ``f(pid) -> bool``
    """
    out = []
    for line in listing.splitlines():
        m = re.match(rf'^({PREFIX}_(\d+)_[ab])\b', line.strip())
        if m and not alive(int(m.group(2))):
            out.append(m.group(1))
    return out


def link_counters(text):
    """Parse ``ip -s link show`` output into ``{'rx_bytes', 'rx_packets', 'tx_bytes', ...}``.

    :param text: output of ``ip -s link show DEV``
    """
    lines = [ln.strip() for ln in text.splitlines()]
    out = {}
    for i, ln in enumerate(lines):
        for kind in ('RX', 'TX'):
            if ln.startswith(kind + ':') and i + 1 < len(lines):
                nums = lines[i + 1].split()
                if len(nums) >= 2 and nums[0].isdigit() and nums[1].isdigit():
                    out[f'{kind.lower()}_bytes'] = int(nums[0])
                    out[f'{kind.lower()}_packets'] = int(nums[1])
    return out


def stats_ms(values_ns):
    """Return ``{'n', 'p50', 'p90', 'p99', 'max'}`` in ms of nanosecond samples (None if empty).

    :param values_ns: sequence of durations, ns
    """
    a = np.asarray(list(values_ns), dtype=float) * 1e-6
    if a.size == 0:
        return {'n': 0, 'p50': None, 'p90': None, 'p99': None, 'max': None}
    return {'n': int(a.size), 'p50': float(np.percentile(a, 50)),
            'p90': float(np.percentile(a, 90)), 'p99': float(np.percentile(a, 99)),
            'max': float(a.max())}


def paired_delays(first, second):
    """Arrival in ``second`` minus arrival in ``first`` of the messages both received.

    :param first: ``{stamp_ns: arrival_ns}`` where the message is published (or nearer to it)
    :param second: ``{stamp_ns: arrival_ns}`` across the link
    :returns: list of ns, in stamp order
    """
    return [second[s] - first[s] for s in sorted(set(first) & set(second))]


def reference_ages(refs, clock_pairs):
    """Age of each reference on arrival: arrival minus its stamp, on one monotonic clock.

    :param refs: ``{stamp_ns (sim): arrival_ns (monotonic)}``
    :param clock_pairs: ``[(stamp_ns, arrival_ns)]`` of a local stream (``ee_pose``), which
        maps sim time to monotonic time by linear interpolation
    :returns: list of ns (references outside the mapped span are left out)
    """
    if len(clock_pairs) < 2:
        return []
    pairs = sorted(clock_pairs)
    sim = np.array([p[0] for p in pairs], dtype=float)
    mono = np.array([p[1] for p in pairs], dtype=float)
    out = []
    for stamp, arrival in sorted(refs.items()):
        if sim[0] <= stamp <= sim[-1]:
            out.append(arrival - float(np.interp(stamp, sim, mono)))
    return out


def summarise(probe_a, probe_b):
    """Turn the two probes' records into the latency figures (see the module docstring).

    :param probe_a: probe record of host A (``reference``, ``ee_pose``: ``[[stamp, arrival]]``)
    :param probe_b: probe record of host B
    """
    ref_a = dict(map(tuple, probe_a.get('reference', [])))
    ref_b = dict(map(tuple, probe_b.get('reference', [])))
    ee_a = dict(map(tuple, probe_a.get('ee_pose', [])))
    ee_b = dict(map(tuple, probe_b.get('ee_pose', [])))
    return {
        'reference_added_ms': stats_ms(paired_delays(ref_a, ref_b)),
        'ee_pose_added_ms': stats_ms(paired_delays(ee_b, ee_a)),
        'reference_age_ms': stats_ms(reference_ages(ref_b, list(ee_b.items()))),
        'received': {'a': {'reference': len(ref_a), 'ee_pose': len(ee_a)},
                     'b': {'reference': len(ref_b), 'ee_pose': len(ee_b)}},
    }


# --------------------------------------------------------------------------------------------
# The probe: runs inside one namespace.

def probe_main(argv):
    """Record arrivals of ``reference_trajectory`` and ``ee_pose``; follow ``/diagnostics``.

    Prints ``GOAL_REACHED`` once the planner's diagnostics say so; on SIGTERM writes
    ``{'reference': [[stamp_ns, arrival_ns]], 'ee_pose': [...], 'diagnostics': {...}}`` to
    ``--out``.

    :param argv: ``--out FILE --name NAME``
    """
    parser = argparse.ArgumentParser(prog='two_hosts probe')
    parser.add_argument('--out', required=True)
    parser.add_argument('--name', default='probe')
    args = parser.parse_args(argv)
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from trajectory_msgs.msg import JointTrajectory

    from ..ros import msgs

    stop = []
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f'hmppi_two_hosts_{args.name}')
    record = {'reference': [], 'ee_pose': [], 'diagnostics': {}, 'goal_reached_mono_ns': None}
    best_effort = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.BEST_EFFORT)
    reliable = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE)

    def stamp_ns(msg):
        return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec

    def on_ref(msg):
        record['reference'].append([stamp_ns(msg), time.monotonic_ns()])

    def on_pose(msg):
        record['ee_pose'].append([stamp_ns(msg), time.monotonic_ns()])

    def on_diag(msg):
        for name, values in msgs.diagnostics_dict(msg).items():
            record['diagnostics'][name] = values
            if (name == PLANNER_STATUS and values.get('goal_reached') is True
                    and record['goal_reached_mono_ns'] is None):
                record['goal_reached_mono_ns'] = time.monotonic_ns()
                print('GOAL_REACHED', flush=True)

    node.create_subscription(JointTrajectory, 'reference_trajectory', on_ref, best_effort)
    node.create_subscription(PoseStamped, 'ee_pose', on_pose, best_effort)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, reliable)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print('PROBE_READY', flush=True)
    try:
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    finally:
        tmp = args.out + '.tmp'
        with open(tmp, 'w') as f:
            json.dump(record, f)
        os.replace(tmp, args.out)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


# --------------------------------------------------------------------------------------------
# Namespaces and processes (root).

def _ip(*args, check=True):
    """Run ``ip ARGS``; return its stdout.

    :param args: arguments of ``ip``
    :param check: raise ``RuntimeError`` with ip's message on failure
    """
    res = subprocess.run(['ip', *args], capture_output=True, text=True, timeout=20)
    if check and res.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {res.stderr.strip() or res.returncode}")
    return res.stdout


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def check_netns():
    """Raise :class:`Skip` with the reason when ``ip netns`` cannot be used here."""
    if shutil.which('ip') is None:
        raise Skip('the ip command (iproute2) is not installed')
    if hasattr(os, 'geteuid') and os.geteuid() != 0:
        raise Skip('ip netns needs root (or CAP_NET_ADMIN and CAP_SYS_ADMIN)')
    probe = f'{PREFIX}_{os.getpid()}_probe'
    res = subprocess.run(['ip', 'netns', 'add', probe], capture_output=True, text=True,
                         timeout=20)
    if res.returncode != 0:
        raise Skip(f'ip netns add is not allowed here: {res.stderr.strip()}')
    subprocess.run(['ip', 'netns', 'del', probe], capture_output=True, timeout=20)


class Hosts:
    """Two namespaces joined by a veth pair, and the processes started in them.

    :param log_dir: where ``<name>.log`` files go
    :param env: ``{'a': env, 'b': env}``
    """

    def __init__(self, log_dir, env):
        self.ns = namespace_names(os.getpid())
        self.log_dir = Path(log_dir)
        self.env = env
        self.procs = {}
        self.made = []

    def setup(self):
        """Remove namespaces of dead runs, then create ours and the link."""
        for name in stale_namespaces(_ip('netns', 'list', check=False), _alive):
            _ip('netns', 'del', name, check=False)
        for h in ('a', 'b'):
            _ip('netns', 'add', self.ns[h])
            self.made.append(self.ns[h])
        _ip('link', 'add', VETH['a'], 'netns', self.ns['a'], 'type', 'veth', 'peer', 'name',
            VETH['b'], 'netns', self.ns['b'])
        for h in ('a', 'b'):
            n = self.ns[h]
            _ip('-n', n, 'link', 'set', 'lo', 'up')
            _ip('-n', n, 'addr', 'add', ADDR[h] + '/24', 'dev', VETH[h])
            _ip('-n', n, 'link', 'set', VETH[h], 'up')
            _ip('-n', n, 'route', 'add', '224.0.0.0/4', 'dev', VETH[h])
        return self

    def counters(self, h):
        """Return the veth's byte and packet counters in host ``h``.

        :param h: ``'a'`` or ``'b'``
        """
        return link_counters(_ip('-n', self.ns[h], '-s', 'link', 'show', VETH[h], check=False))

    def start(self, name, h, cmd):
        """Start ``cmd`` in host ``h``'s namespace, in its own process group, logging to a file.

        :param name: process key (and log file name)
        :param h: ``'a'`` or ``'b'``
        :param cmd: argv
        :returns: the ``Popen``
        """
        log = open(self.log_dir / f'{name}.log', 'ab')
        # The probes report on stdout (read by the supervisor); everything else goes to logs.
        out = subprocess.PIPE if name.startswith('probe') else log
        p = subprocess.Popen(['ip', 'netns', 'exec', self.ns[h], *cmd], env=self.env[h],
                             stdout=out, stderr=log, start_new_session=True)
        log.close()
        self.procs[name] = p
        return p

    def dead(self, names):
        """Return ``{name: exit code}`` of the named processes that have exited.

        :param names: process keys
        """
        return {n: self.procs[n].returncode for n in names
                if n in self.procs and self.procs[n].poll() is not None}

    def stop(self, names, timeout=10.0):
        """SIGTERM the named process groups, wait, then SIGKILL what is left.

        :param names: process keys
        :param timeout: s to wait for a clean exit
        """
        names = [n for n in names if n in self.procs]
        for n in names:
            if self.procs[n].poll() is None:
                try:
                    os.killpg(self.procs[n].pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + timeout
        for n in names:
            try:
                self.procs[n].wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
            try:
                os.killpg(self.procs[n].pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
            if self.procs[n].poll() is None:
                self.procs[n].wait(5)

    def teardown(self):
        """Stop every process and delete the namespaces (the veth goes with them)."""
        self.stop(list(self.procs))
        for name in self.made:
            _ip('netns', 'del', name, check=False)
        self.made = []


def node_command(name, params, rules):
    """Return the argv of one node.

    :param name: ``sim``, ``planner`` or ``controller``
    :param params: ``--params-file``
    :param rules: extra ``NAME:=VALUE`` parameter rules
    """
    cmd = [sys.executable, '-m', NODES[name], '--ros-args', '--params-file', str(params)]
    for rule in rules:
        cmd += ['-p', rule]
    return cmd


def _read_lines(procs, timeout):
    """Return ``[(name, line)]`` of the probes' stdout within ``timeout`` s.

    :param procs: ``{name: Popen}`` with piped stdout
    :param timeout: s
    """
    fds = {p.stdout.fileno(): n for n, p in procs.items() if p.stdout and p.poll() is None}
    if not fds:
        time.sleep(timeout)
        return []
    ready, _, _ = select.select(list(fds), [], [], timeout)
    out = []
    for fd in ready:
        line = os.read(fd, 4096).decode(errors='replace')
        out += [(fds[fd], ln) for ln in line.splitlines() if ln]
    return out


def parse_rules(sets):
    """Split ``NODE:NAME:=VALUE`` rules by node.

    :param sets: the ``--set`` values
    :returns: ``{node: ['NAME:=VALUE', ...]}``
    :raises ValueError: a rule that is not of that form
    """
    rules = {n: [] for n in NODES}
    for s in sets:
        node, _, rule = s.partition(':')
        if node not in rules or ':=' not in rule:
            raise ValueError(f'--set wants sim|planner|controller:NAME:=VALUE, got {s!r}')
        rules[node].append(rule)
    return rules


def run(args, result):
    """Set the hosts up, run the stack across them, measure, tear down.

    :param args: parsed command line
    :param result: dict filled in as the run goes (so an interrupted run still reports)
    :returns: exit code
    """
    check_netns()
    base = Path(os.environ.get('HMPPI_LOG_DIR') or ROOT / 'log')
    log_dir = Path(args.log_dir or base / f'two_hosts_{time.strftime("%Y%m%d_%H%M%S")}'
                   f'_{os.getpid()}')
    log_dir.mkdir(parents=True, exist_ok=True)
    env = {h: dds_env(args.domain, args.discovery, ADDR['b' if h == 'a' else 'a'])
           for h in ('a', 'b')}
    layout = LAYOUTS[args.layout]
    rules = parse_rules(args.set)
    result.update({'layout': args.layout, 'discovery': args.discovery,
                   'domain_id': args.domain, 'addresses': dict(ADDR),
                   'hosts': {n: layout[n] for n in NODES}, 'log_dir': str(log_dir),
                   'goal_reached': False})
    hosts = Hosts(log_dir, env)
    code = EXIT_FAIL
    t_start = time.monotonic()
    try:
        hosts.setup()
        result['namespaces'] = dict(hosts.ns)
        before = {h: hosts.counters(h) for h in ('a', 'b')}
        outs = {h: log_dir / f'probe_{h}.json' for h in ('a', 'b')}
        probe = {h: hosts.start(f'probe_{h}', h, [sys.executable, '-m', MODULE, '--probe',
                                                  '--out', str(outs[h]), '--name', h])
                 for h in ('a', 'b')}
        for name in ('sim', 'controller', 'planner'):
            hosts.start(name, layout[name], node_command(name, args.params, rules[name]))
        result['pids'] = {n: p.pid for n, p in hosts.procs.items()}
        print(f'[two_hosts] {args.layout}: planner in {hosts.ns[layout["planner"]]} '
              f'({ADDR[layout["planner"]]}), sim + controller in {hosts.ns["b"]} ({ADDR["b"]}); '
              f'domain {args.domain}, discovery {args.discovery}, UDPv4 only; logs in '
              f'{log_dir}', flush=True)
        deadline = t_start + args.timeout
        t_goal = None
        code = EXIT_TIMEOUT
        while True:
            now = time.monotonic()
            if t_goal is not None and now - t_goal >= args.measure:
                code = EXIT_OK
                break
            if now >= deadline:
                break
            dead = hosts.dead(list(NODES) + ['probe_a', 'probe_b'])
            if dead:
                result['dead'] = dead
                code = EXIT_CRASH
                break
            for name, line in _read_lines({f'probe_{h}': probe[h] for h in ('a', 'b')}, 0.2):
                if line.strip() == 'GOAL_REACHED' and name == 'probe_b' and t_goal is None:
                    t_goal = time.monotonic()
                    result['goal_reached'] = True
                    result['time_to_goal_wall_s'] = t_goal - t_start
                    print(f'[two_hosts] goal reached after {t_goal - t_start:.1f} s (wall, '
                          f'from setup); measuring {args.measure:g} s more', flush=True)
        hosts.stop(['probe_a', 'probe_b'])
        after = {h: hosts.counters(h) for h in ('a', 'b')}
        result['veth'] = {h: {k: after[h].get(k, 0) - before[h].get(k, 0) for k in after[h]}
                          for h in ('a', 'b')}
        records = {}
        for h in ('a', 'b'):
            try:
                records[h] = json.loads(outs[h].read_text())
            except (OSError, ValueError):
                records[h] = {}
        result.update(summarise(records['a'], records['b']))
        diag = records['b'].get('diagnostics', {})
        keep = {PLANNER_STATUS: ('rate_hz', 'compute_ms_p50', 'position_error_m',
                                 'orientation_error_rad', 'time_to_goal_s', 'goal_reached'),
                CONTROLLER_STATUS: ('rate_hz', 'compute_ms_p50', 'latency_ms_p50',
                                    'latency_ms_p99', 'reference_age_s', 'holding')}
        result['diagnostics'] = {name: {k: diag[name].get(k) for k in keys}
                                 for name, keys in keep.items() if name in diag}
        sims = [n for n in diag if n.startswith(SIM_STATUS_PREFIX)]
        if sims:
            result['diagnostics'][sims[0]] = {
                k: diag[sims[0]].get(k) for k in ('real_time_factor', 'step_rate_hz',
                                                  'command_rate_hz', 'late_ticks', 'sched_fifo')}
        if code == EXIT_TIMEOUT:
            result['reason'] = f'goal not reached within {args.timeout:g} s'
        elif code == EXIT_CRASH:
            result['reason'] = f'process(es) exited: {result["dead"]}'
            result['log_tails'] = {n: _tail(log_dir / f'{n}.log') for n in result['dead']}
    finally:
        # A second signal must not cut the teardown short (SIGKILL still would).
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, signal.SIG_IGN)
        hosts.teardown()
        result['wall_s'] = time.monotonic() - t_start
    return code


def _tail(path, lines=15):
    try:
        return '\n'.join(Path(path).read_text(errors='replace').splitlines()[-lines:])
    except OSError:
        return ''


def report(result):
    """Format the result for the terminal.

    :param result: dict from :func:`run`
    """
    def fmt(s):
        if not s or s.get('p50') is None:
            return 'no samples'
        return f"p50 {s['p50']:.2f} / p99 {s['p99']:.2f} / max {s['max']:.2f} ms (n={s['n']})"

    lines = [f"[two_hosts] goal reached: {result['goal_reached']} ({result['layout']}, "
             f"{result['discovery']} discovery)"]
    if 'reference_added_ms' in result:
        lines += [
            f"  reference A->B, added by the link: {fmt(result['reference_added_ms'])}",
            f"  ee_pose   B->A, added by the link: {fmt(result['ee_pose_added_ms'])}",
            f"  reference age at the controller's host (stamp -> arrival): "
            f"{fmt(result['reference_age_ms'])}"]
    for h, c in result.get('veth', {}).items():
        lines.append(f"  veth in {h}: tx {c.get('tx_packets', 0)} packets / "
                     f"{c.get('tx_bytes', 0)} B, rx {c.get('rx_packets', 0)} packets / "
                     f"{c.get('rx_bytes', 0)} B")
    for name, d in result.get('diagnostics', {}).items():
        lines.append(f'  {name}: ' + ', '.join(
            f'{k} {v:.3g}' if isinstance(v, float) else f'{k} {v}' for k, v in d.items()))
    if result.get('reason'):
        lines.append(f"  failed: {result['reason']}")
    for n, tail in result.get('log_tails', {}).items():
        lines.append(f'  --- {n}.log ---\n' + '\n'.join('    ' + t for t in tail.splitlines()))
    return '\n'.join(lines)


def _on_signal(signum, frame):
    # Turn SIGTERM/SIGHUP into an exception so the finally clause tears the hosts down.
    raise SystemExit(128 + signum)


def main(argv=None):
    """Entry point: ``python -m hmppi_ros.tools.two_hosts`` (see the module docstring).

    :param argv: arguments (default ``sys.argv[1:]``)
    :returns: exit status
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ['--probe']:
        return probe_main(argv[1:])
    parser = argparse.ArgumentParser(
        prog='two_hosts', description='Planner in one network namespace, sim and controller in '
        'another, joined by a veth pair; waits for goal_reached and measures the latency the '
        'link adds.')
    parser.add_argument('--discovery', choices=('subnet', 'static'), default='subnet',
                        help='subnet: multicast on the link (default); static: LOCALHOST + '
                             'ROS_STATIC_PEERS, unicast only')
    parser.add_argument('--layout', choices=tuple(LAYOUTS), default='split',
                        help='split: planner in A (default); single: all nodes in B, the '
                             'same-host baseline')
    env_domain = os.environ.get('ROS_DOMAIN_ID', '')
    parser.add_argument('--domain', type=int,
                        default=int(env_domain) if env_domain.isdigit() else DEFAULT_DOMAIN,
                        help='ROS_DOMAIN_ID of both hosts (default $ROS_DOMAIN_ID or '
                             f'{DEFAULT_DOMAIN}; the namespaces are private, so no other '
                             'stack can collide with it)')
    parser.add_argument('--params', default=str(ROOT / 'config' / 'fixed_base.yaml'),
                        help='--params-file of every node (default config/fixed_base.yaml)')
    parser.add_argument('--set', action='append', default=[], metavar='NODE:NAME:=VALUE',
                        help='extra parameter rule for one node (repeatable)')
    parser.add_argument('--timeout', type=float, default=150.0,
                        help='s to wait for goal_reached (default 150)')
    parser.add_argument('--measure', type=float, default=5.0,
                        help='s to keep measuring after the goal is reached (default 5)')
    parser.add_argument('--json', metavar='FILE', help='write the result as JSON')
    parser.add_argument('--log-dir', help='node and probe logs (default '
                        '$HMPPI_LOG_DIR or log/, then two_hosts_<time>)')
    args = parser.parse_args(argv)
    if not 0 <= args.domain <= 101:
        parser.error('--domain must be in 0..101')
    try:
        parse_rules(args.set)
    except ValueError as exc:
        parser.error(str(exc))
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _on_signal)
    result = {}
    try:
        code = run(args, result)
    except Skip as exc:
        print(f'[two_hosts] skipped: {exc}', file=sys.stderr)
        result['skipped'], code = str(exc), EXIT_SKIP
    except (RuntimeError, ValueError, OSError) as exc:
        print(f'[two_hosts] failed: {exc}', file=sys.stderr)
        result['error'], code = str(exc), EXIT_FAIL
    except KeyboardInterrupt:
        print('[two_hosts] interrupted: hosts torn down', file=sys.stderr)
        result['error'], code = 'interrupted', 130
    except SystemExit as exc:
        print(f'[two_hosts] terminated (exit {exc.code}): hosts torn down', file=sys.stderr)
        result['error'], code = 'terminated', int(exc.code)
    if 'skipped' not in result and 'error' not in result:
        print(report(result), flush=True)
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(result, f, indent=2, default=str)
            f.write('\n')
    return code


if __name__ == '__main__':
    sys.exit(main())
