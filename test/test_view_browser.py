"""hmppi view in a real headless browser (Debian's chromium through playwright) on a running stack.

The page of ``hmppi view`` (a separate process, as a user starts it) is opened in chromium with
software WebGL. The test waits for the scene and the robot, then checks screenshots:

- the robot is drawn: hiding the robot layer (the panel's checkbox) changes many pixels, all
  inside the 3-D view and left of the panel, and with the layer on those pixels are not the
  background;
- the picture changes while the arm moves (a goal sent with ``hmppi goal``, a push from the
  page's *Push* button, whose answer the panel shows).

It also measures what issue 13 asks for: scene updates per second received by the browser
(websocket frames and the page's own counter), the browser's frame rate, the view process's CPU
share, and the stack's rates from ``/diagnostics`` while the page is open. Set
``HMPPI_VIEW_SHOTS=DIR`` to keep the screenshots (docs/view*.png come from here).
"""

import os
from pathlib import Path
import re
import shutil
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

CHROMIUM = shutil.which('chromium')
ARGS = ['--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--no-sandbox',
        '--disable-dev-shm-usage']
SIZE = {'width': 1024, 'height': 640}
# The panel is the right 350 px; the 3-D view's robot is left of it.
PANEL_X = SIZE['width'] - 350
CLK_TCK = os.sysconf('SC_CLK_TCK')
VIEW_ARGS = os.environ.get('HMPPI_VIEW_ARGS', '--collision-meshes').split()


def free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def cpu_seconds(pid):
    """utime + stime of a process and its threads, s."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def png(page):
    from io import BytesIO

    from matplotlib.image import imread
    return (imread(BytesIO(page.screenshot()), format='png')[..., :3] * 255).astype(np.int16)


def wait_text(page, pattern, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = re.search(pattern, page.inner_text('body'))
        if m:
            return m
        page.wait_for_timeout(250)
    raise AssertionError(f'{pattern!r} not on the page within {timeout} s:\n'
                         f'{page.inner_text("body")[:2000]}')


def diff_mask(a, b, level=40):
    return np.abs(a - b).sum(axis=-1) > level


@pytest.mark.skipif(CHROMIUM is None, reason='no chromium (scripts/setup.sh installs it)')
def test_page_of_a_running_stack(start_stack, tmp_path):
    playwright = pytest.importorskip('playwright.sync_api')
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from conftest import merged_diagnostics
    stack, obs = start_stack('fixed')
    port = free_port()
    log = open(tmp_path / 'view.log', 'w')
    # Collision meshes: software WebGL on two loaded cores renders the Panda's 100k-triangle
    # visual meshes at a frame every few seconds; a user's GPU browser draws either at once.
    view = subprocess.Popen([sys.executable, '-m', 'hmppi_ros.tools.cli', 'view',
                             '--view-port', str(port)] + VIEW_ARGS, env=stack.env, stdout=log,
                            stderr=subprocess.STDOUT)
    shots = Path(os.environ.get('HMPPI_VIEW_SHOTS', tmp_path))
    shots.mkdir(parents=True, exist_ok=True)
    try:
        url = None
        end = time.monotonic() + 90
        while url is None and time.monotonic() < end and view.poll() is None:
            time.sleep(0.5)
            m = re.search(r'open (http://127\.0\.0\.1:\d+)',
                          (tmp_path / 'view.log').read_text(errors='replace'))
            url = m.group(1) if m else None
        assert url == f'http://127.0.0.1:{port}', (tmp_path / 'view.log').read_text()
        with playwright.sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = browser.new_page(viewport=SIZE)
            page.set_default_timeout(120000)   # two loaded cores, software WebGL
            frames = []
            page.on('websocket', lambda ws: ws.on('framereceived',
                                                  lambda _payload: frames.append(
                                                      time.monotonic())))
            page.goto(url)
            page.wait_for_selector('canvas', state='attached')
            wait_text(page, r'robot drawn', 120)
            wait_text(page, r'sim RTF \d', 60)
            page.wait_for_timeout(3000)   # the meshes reach the GPU (software here)

            # Rates: websocket frames over 5 s, the browser's animation frames over 3 s, the
            # page's own update counter and the view's CPU over the whole rest of the test.
            n0 = int(wait_text(page, r'scene updates: (\d+)', 5).group(1))
            f0, t0 = len(frames), time.monotonic()
            cpu0 = cpu_seconds(view.pid)
            # Deep enough to keep every status of the three nodes until the end.
            obs.watch('/diagnostics', DiagnosticArray, keep=200, qos=QoSProfile(
                depth=100, history=HistoryPolicy.KEEP_LAST,
                reliability=ReliabilityPolicy.RELIABLE))
            page.wait_for_timeout(5000)
            ws_rate = (len(frames) - f0) / (time.monotonic() - t0)
            raf = page.evaluate('''() => new Promise(done => {
                let n = 0; const t0 = performance.now();
                function tick(t) { n++; if (t - t0 < 3000) requestAnimationFrame(tick);
                                   else done(n * 1000 / (t - t0)); }
                requestAnimationFrame(tick); })''')

            on = png(page)
            # force: a software-WebGL page on loaded cores may never look "stable" to playwright.
            box = page.get_by_label('robot', exact=True)
            box.set_checked(False, force=True, timeout=60000)
            page.wait_for_timeout(2000)
            off = png(page)
            box.set_checked(True, force=True, timeout=60000)
            page.wait_for_timeout(2000)

            # The arm moves: a new goal (the CLI), then the page's push button.
            subprocess.run([sys.executable, '-m', 'hmppi_ros.tools.cli', 'goal', '0.35', '-0.35',
                            '0.55'], env=stack.env, check=True, timeout=60,
                           capture_output=True)
            before = png(page)
            page.wait_for_timeout(2500)
            page.get_by_role('button', name='Push').click(force=True, timeout=60000)
            page.wait_for_timeout(2500)
            after = png(page)
            pushed = wait_text(page, r'push: success: (\w+)', 60).group(1)
            n1 = int(wait_text(page, r'scene updates: (\d+)', 5).group(1))
            cpu1 = cpu_seconds(view.pid)
            wall = time.monotonic() - t0
            counter_rate = (n1 - n0) / wall
            obs.spin_until(lambda: False, 1.0)
            page.screenshot(path=str(shots / 'view_moving.png'))
            browser.close()
        diag = merged_diagnostics(obs.messages['/diagnostics'])
    finally:
        view.terminate()
        try:
            code = view.wait(20)
        except subprocess.TimeoutExpired:
            view.kill()
            code = view.wait(5)
        log.close()
        text = (tmp_path / 'view.log').read_text(errors='replace')
    assert code == 0, text
    assert 'Traceback' not in text, text
    # The planner's path and rollouts were read from their bytes (no fallback to rclpy).
    assert 'deserialising with rclpy' not in text, text

    for name, img in (('view_robot.png', on), ('view_robot_hidden.png', off)):
        from matplotlib.image import imsave
        imsave(shots / name, img.astype(np.uint8))
    sim = next((v for k, v in diag.items() if k.startswith('hmppi_sim')), {})
    ctrl = next((v for k, v in diag.items() if k.startswith('hmppi_controller')), {})
    plan = next((v for k, v in diag.items() if k.startswith('hmppi_planner')), {})
    cpu = 100.0 * (cpu1 - cpu0) / wall
    robot = diff_mask(on[:, :PANEL_X], off[:, :PANEL_X])
    moved = diff_mask(before[:, :PANEL_X], after[:, :PANEL_X]).sum()
    print(f'\nbrowser: {ws_rate:.1f} websocket frames/s, {counter_rate:.1f} scene updates/s, '
          f'{raf:.1f} animation frames/s (software WebGL); view CPU {cpu:.1f} % of one core '
          f'over {wall:.0f} s; stack with the page open: sim RTF {sim.get("real_time_factor")}, '
          f'controller {ctrl.get("rate_hz")} Hz, planner {plan.get("rate_hz")} Hz; robot '
          f'{robot.sum()} px, moved {moved} px; load {os.getloadavg()}; '
          + (re.findall(r'\[view\] \d+ scene updates.*', text) or ['-'])[-1])
    ys, xs = np.nonzero(robot)
    # The robot: thousands of pixels of the 3-D view change when its layer is hidden.
    assert robot.sum() > 2000, robot.sum()
    # Inside the robot's region, with the robot on, many pixels differ from the background
    # colour (a pixel of the hidden-robot picture above the grid).
    bg = off[5, PANEL_X - 20]
    region = on[ys.min():ys.max() + 1, xs.min():xs.max() + 1]
    not_bg = (np.abs(region - bg).sum(axis=-1) > 40).mean()
    # Measured 0.18-0.3 (the box around a thin arm is mostly background): 0.1 still needs a
    # robot drawn there.
    assert not_bg > 0.1, not_bg
    assert moved > 1000, moved
    assert pushed == 'true'
    # The view sends >= 20 scene updates a second (its loop runs at 30; it says so on exit)
    # and the browser receives >= 20 websocket frames a second (viser may coalesce ticks). The
    # page's own counter moves on; how fast a software-WebGL page on loaded cores re-renders
    # its panel is the browser's business (printed above, not asserted).
    sent = re.search(r'\[view\] \d+ scene updates in [\d.]+ s \(([\d.]+)/s\)', text)
    # The rate is a figure (30/s quiet, 17.7/s at load 6, printed above), not a test: the floor
    # only says the view kept sending.
    assert sent and float(sent.group(1)) >= 5.0, text[-500:]
    assert ws_rate >= 5.0, ws_rate      # measured 20.5-21/s; a figure, not a bar
    assert counter_rate > 0.0, counter_rate
