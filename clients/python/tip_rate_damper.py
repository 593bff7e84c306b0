"""The control law both Python example controllers run, whatever carries their messages
(iceoryx2 in controller.py, Zenoh in zenoh_controller.py): a deflection against the rate of the
first surface's tip deflection, clipped to a limit, on the chosen control channels, with an
optional 1 - cos gust request."""

import time

import aeroplant_messages as m


def monotonic_ns():
    """CLOCK_MONOTONIC, the clock the server reads round trips on."""
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


class TipRateDamper:
    def __init__(self, controller_id, kd, max_deflection_rad, channels, gust_m_s=None):
        self.controller_id = controller_id
        self.kd = kd
        self.max_deflection_rad = max_deflection_rad
        self.channels = channels
        self.gust_m_s = gust_m_s
        self.last_step = None
        self.last_z = None

    def answer(self, state):
        """The input answering `state`, or None for a state already answered."""
        h = state.header
        if h.step == self.last_step:
            return None
        z = state.tip_displacement_m[0][2]
        fresh = self.last_z is not None and self.last_step is not None and h.step > self.last_step
        rate = (z - self.last_z) / ((h.step - self.last_step) * h.dt_s) if fresh else 0.0
        self.last_step, self.last_z = h.step, z
        msg = m.Input()
        msg.layout_version = m.LAYOUT_VERSION
        msg.controller_id = self.controller_id
        msg.step_answered = h.step
        delta = max(-self.max_deflection_rad, min(self.max_deflection_rad, -self.kd * rate))
        for c in self.channels:
            if 0 <= c < min(m.MAX_CONTROLS, h.control_count):
                msg.channels |= 1 << c
                msg.control_deflection_rad[c] = delta
        if self.gust_m_s is not None:
            msg.channels |= m.CHANNEL_GUST
            msg.gust_kind = 1
            msg.gust_amplitude_m_s = self.gust_m_s
        msg.send_time_ns = monotonic_ns()
        return msg
