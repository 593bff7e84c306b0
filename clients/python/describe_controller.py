"""An aeroplant controller built from ``aeroplant describe --json`` alone.

It imports nothing of the project: the ctypes structures of the state, input and telemetry are
built at start-up from the description's variables (name, element type, byte offset, count),
their iceoryx2 type names, sizes and alignments; the service names, event ids, state flags,
input channel bits and the liveness rules come from the same JSON. It opens the services (the
server creates them), answers every new state with a constant deflection on control 0 and,
optionally, a constant gust, and watches the telemetry's heartbeat to see the server die.

    aeroplant describe --json --instance NAME > d.json
    python3 clients/python/describe_controller.py d.json [--ipc-prefix P] [--controller-id 300]

Prints ``key=value`` lines at exit: ``answered``, ``applied_ok`` (a state showed the commanded
deflection applied), ``end`` (``shutdown``: the server's last state; ``server_gone``: the
heartbeat stood still, with ``gone_silent_s``; ``timeout``: ``--seconds`` passed).
"""

import argparse
import ctypes
import json
import sys
import time

import iceoryx2 as iox2

CTYPES = {"u32": ctypes.c_uint32, "u64": ctypes.c_uint64, "f64": ctypes.c_double}


def field_name(name):
    """A variable's name as a ctypes field: ``header.step`` becomes ``header__step``."""
    return name.replace(".", "__")


def build_struct(desc):
    """A flat ctypes Structure laid out as ``desc`` (one message of describe --json) says."""
    fields, end = [], 0
    for v in sorted(desc["variables"], key=lambda v: v["offset"]):
        if v["offset"] > end:
            fields.append((f"_gap{end}", ctypes.c_uint8 * (v["offset"] - end)))
        t = CTYPES[v["type"]]
        if v["count"] > 1:
            t = t * v["count"]
        fields.append((field_name(v["name"]), t))
        end = v["offset"] + ctypes.sizeof(t)
    if desc["size"] > end:
        fields.append(("_tail", ctypes.c_uint8 * (desc["size"] - end)))
    type_name = desc["type_name"]
    cls = type(
        type_name.replace(":", "_"),
        (ctypes.Structure,),
        {"_fields_": fields, "type_name": staticmethod(lambda: type_name)},
    )
    for v in desc["variables"]:
        if getattr(cls, field_name(v["name"])).offset != v["offset"]:
            raise SystemExit(f"{type_name}: {v['name']} not at offset {v['offset']}")
    if ctypes.sizeof(cls) != desc["size"] or ctypes.alignment(cls) != desc["align"]:
        raise SystemExit(f"{type_name}: size or alignment differs from the description")
    return cls


def monotonic_ns():
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def open_until(build, seconds):
    """Retries an iceoryx2 open until it succeeds (the server creates the services)."""
    t0 = time.monotonic()
    while True:
        try:
            return build()
        except Exception:  # the service does not exist yet
            if time.monotonic() - t0 > seconds:
                raise
            time.sleep(0.05)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("describe", help="output of aeroplant describe --json ('-': stdin)")
    ap.add_argument("--ipc-prefix", default=None)
    ap.add_argument("--controller-id", type=int, default=300)
    ap.add_argument("--deflection-rad", type=float, default=0.05, help="on control 0")
    ap.add_argument("--gust-m-s", type=float, default=None, help="also a constant gust")
    ap.add_argument("--hang-at", type=int, default=0, help="stop answering after N answers")
    ap.add_argument("--marker", default=None, help="file written when hanging or watching")
    ap.add_argument("--seconds", type=float, default=60.0)
    a = ap.parse_args(argv)

    d = json.load(sys.stdin if a.describe == "-" else open(a.describe))
    State, Input, Telemetry = (build_struct(d[k]) for k in ("state", "input", "telemetry"))
    svc = d["services"]
    # Each event service has its data service's name (describe's services.events when given).
    events = svc.get("events", {})
    flag = dict(d["state_flags"])
    chan = dict(d["input_channels"])
    live = d["liveness"]

    cfg = iox2.config.default()
    if a.ipc_prefix:
        cfg.global_cfg.prefix = iox2.FileName.new(a.ipc_prefix)
    node = (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new(f"describe-controller-{a.controller_id}"))
        .config(cfg)
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )

    def pubsub(name, payload):
        return open_until(
            lambda: node.service_builder(iox2.ServiceName.new(name)).publish_subscribe(payload).open(),
            a.seconds,
        )

    def event(key):
        name = events.get(key, svc[key])
        return open_until(lambda: node.service_builder(iox2.ServiceName.new(name)).event().open(), a.seconds)

    state_svc = pubsub(svc["state"], State)
    input_svc = pubsub(svc["input"], Input)
    tel_svc = pubsub(svc["telemetry"], Telemetry)
    state_ev, input_ev = event("state"), event("input")
    # History 1: a (re)started controller gets the state the server waits on (liveness.rejoin_rule).
    sub = state_svc.subscriber_builder().history_request(1).create()
    tel_sub = tel_svc.subscriber_builder().history_request(1).create()
    pub = input_svc.publisher_builder().create()
    listener = state_ev.listener_builder().create()
    notifier = input_ev.notifier_builder().default_event_id(iox2.EventId.new(svc["input_event_id"])).create()
    waitset = iox2.WaitSetBuilder.new().signal_handling_mode(iox2.SignalHandlingMode.Disabled).create(iox2.ServiceType.Ipc)
    guard = waitset.attach_notification(listener)

    answered, applied_ok, last_step, end, gone_s = 0, False, None, "timeout", None
    beat, beat_changed_ns, beat_interval_ns = None, None, live["heartbeat_interval_ns"]
    marked = False
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < a.seconds:
            waitset.wait_and_process_with_timeout(iox2.Duration.from_millis(100))
            listener.try_wait()
            while True:  # the heartbeat
                t = tel_sub.receive()
                if t is None:
                    break
                tel = Telemetry.from_buffer_copy(t.payload().contents)
                if tel.heartbeat != beat:
                    beat, beat_changed_ns = tel.heartbeat, monotonic_ns()
                    beat_interval_ns = tel.heartbeat_interval_ns or beat_interval_ns
            if beat_changed_ns is not None:
                silent_ns = monotonic_ns() - beat_changed_ns
                if silent_ns > live["heartbeat_misses"] * beat_interval_ns:
                    end, gone_s = "server_gone", silent_ns * 1e-9
                    break
                if a.marker and not marked and a.hang_at == 0 and answered > 0:
                    open(a.marker, "w").write("watching")
                    marked = True
            newest = None
            while True:
                sample = sub.receive()
                if sample is None:
                    break
                newest = State.from_buffer_copy(sample.payload().contents)
            if newest is None:
                continue
            if newest.header__flags & flag["shutting_down"]:
                end = "shutdown"
                break
            step = newest.header__step
            if step == last_step:
                continue
            last_step = step
            if step > 1 and abs(newest.applied_control_rad[0] - a.deflection_rad) < 1e-12:
                applied_ok = True
            if a.hang_at and answered >= a.hang_at:
                if a.marker:
                    open(a.marker, "w").write(str(answered))
                time.sleep(3600)
            msg = Input()
            msg.layout_version = d["layout_version"]
            msg.controller_id = a.controller_id
            msg.step_answered = step
            msg.channels = 1 << 0
            msg.control_deflection_rad[0] = a.deflection_rad
            if a.gust_m_s is not None:
                msg.channels |= chan["gust"]
                msg.gust_kind = 1
                msg.gust_amplitude_m_s = a.gust_m_s
            msg.send_time_ns = monotonic_ns()
            pub.send_copy(msg)
            notifier.notify()
            answered += 1
    finally:
        del guard
    print(f"answered={answered}")
    print(f"applied_ok={int(applied_ok)}")
    print(f"end={end}")
    if gone_s is not None:
        print(f"gone_silent_s={gone_s:.3f}")
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
