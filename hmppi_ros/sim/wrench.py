"""Schedule of external wrenches on links, with Gazebo ``ApplyLinkWrench`` semantics.

``push(link, force, torque, duration)``: ``duration < 0`` applies until cleared, ``0`` applies
nothing, anything shorter than one physics step applies for exactly one step; otherwise the
wrench acts for ``ceil(duration / dt)`` steps, so the impulse is ``force * duration`` to within
one step. ``set_wrench`` holds a persistent wrench per link (a zero wrench clears it), as the
``~/apply_wrench`` topic does. Wrenches are in the world frame, the force acting at the link
frame origin. PyBullet clears external forces after every ``stepSimulation``, so the world asks
:meth:`WrenchSchedule.active` once per step and re-applies what it returns.

Time is counted in whole steps, not float seconds, so a 0.2 s push at 1 kHz is 200 steps, never
199 or 201.
"""

import math

import numpy as np


def _vec3(value, what):
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f'{what} must be 3 finite numbers, got {value!r}')
    return v


class WrenchSchedule:
    """Timed and persistent link wrenches.

    :param dt: physics step, s
    :param link_names: valid link names; None accepts any name
    """

    def __init__(self, dt, link_names=None):
        self.dt = float(dt)
        self.link_names = None if link_names is None else list(link_names)
        self._pushes = []  # [link, force, torque, first_step, end_step (None: forever)]
        self._persistent = {}

    def check_link(self, link):
        """Raise ``ValueError`` naming the valid links if ``link`` is not one of them.

        :param link: link name
        """
        if self.link_names is not None and link not in self.link_names:
            raise ValueError(f'unknown link "{link}"; valid links: ' + ', '.join(self.link_names))

    def push(self, link, force, torque=(0.0, 0.0, 0.0), duration=0.0, step=0):
        """Schedule a wrench starting at physics step ``step``.

        :param link: link name
        :param force: ``(3,)`` world-frame force at the link origin, N
        :param torque: ``(3,)`` world-frame torque, N*m
        :param duration: s; ``< 0`` until :meth:`clear`, ``0`` nothing, else at least one step
        :param step: index of the first physics step it acts on
        :returns: number of steps it will act (``-1`` for continuous, ``0`` for none)
        """
        self.check_link(link)
        f = _vec3(force, 'force')
        t = _vec3(torque, 'torque')
        duration = float(duration)
        if not math.isfinite(duration):
            raise ValueError(f'duration must be finite, got {duration!r}')
        if duration == 0.0:
            return 0
        if duration < 0.0:
            self._pushes.append([link, f, t, int(step), None])
            return -1
        # A tiny tolerance keeps 0.2 / 0.001 = 200.00000000000003 at 200 steps.
        n = max(1, math.ceil(duration / self.dt - 1e-9))
        self._pushes.append([link, f, t, int(step), int(step) + n])
        return n

    def set_wrench(self, link, force, torque=(0.0, 0.0, 0.0)):
        """Hold a persistent wrench on a link (replacing its previous one); zero clears it.

        :param link: link name
        :param force: ``(3,)`` world-frame force, N
        :param torque: ``(3,)`` world-frame torque, N*m
        """
        self.check_link(link)
        f = _vec3(force, 'force')
        t = _vec3(torque, 'torque')
        if not np.any(f) and not np.any(t):
            self._persistent.pop(link, None)
        else:
            self._persistent[link] = (f, t)

    def clear(self):
        """Drop every push and persistent wrench."""
        self._pushes.clear()
        self._persistent.clear()

    def active(self, step):
        """Summed wrench per link acting on physics step ``step``; expired pushes are dropped.

        :param step: physics step index
        :returns: ``{link: (force (3,), torque (3,))}``, empty when nothing acts
        """
        if not self._pushes and not self._persistent:
            return {}
        self._pushes = [p for p in self._pushes if p[4] is None or p[4] > step]
        out = {}
        for link, (f, t) in self._persistent.items():
            out[link] = (f.copy(), t.copy())
        for link, f, t, first, _ in self._pushes:
            if first > step:
                continue
            if link in out:
                out[link] = (out[link][0] + f, out[link][1] + t)
            else:
                out[link] = (f.copy(), t.copy())
        return out

    def __bool__(self):
        """Return True while any wrench is scheduled or held."""
        return bool(self._pushes or self._persistent)
