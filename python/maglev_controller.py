"""A controller of one's own for a maglev stack, in one Python function.

    import maglev_controller

    def step(m, drive, command):
        command.voltage_v = ...  # from m.gap_m, m.velocity_m_s, drive.reference_m

    maglev_controller.run(step)

Run it in control-proc's place, in lock-step or in real time:

    supervisor run --rig suspension --clock lockstep \\
        --controller-cmd 'python3 my_controller.py'

The supervisor starts the command with the stack in its environment
(MAGLEV_*, listed by `supervisor contract --rig R`). This module, on top of
the PyPI `iceoryx2` package, creates a node with the stack's iceoryx2
configuration, opens the measurement, drive and command services with the
contract's settings and type names, does the start handshake, keeps the
lock-step rule (every measurement answered in order, once its tick's drive
is here), and ends when the run does (a drive with stop, stdin closed,
SIGTERM), removing its ports.

`step(m, drive, command)` gets the measurement, the newest drive and a
command of zeroes with its numbering and stamps set (seq, t_sim_ns,
t_sensor_sample_ns, t_ctrl_receive_ns); it fills in the outputs.
t_ctrl_publish_ns is set as it is sent. The types are the contract's
ctypes structures (`Stack().types`), their fields those of
`supervisor contract --rig R`.
"""

import ctypes
import importlib.util
import json
import os
import signal
import sys
import threading
import time

try:
    import iceoryx2 as iox2
except ImportError as e:
    raise SystemExit(
        "maglev_controller: cannot import iceoryx2 (%s): install the PyPI package with "
        "`pip install iceoryx2==0.10.0`" % e
    ) from e

__all__ = ["Stack", "run"]

# The variables the supervisor sets (maglev::rigs::contract::env).
_ENV = (
    "MAGLEV_STACK",
    "MAGLEV_ICEORYX2_CONFIG",
    "MAGLEV_CLOCK",
    "MAGLEV_CONTRACT",
    "MAGLEV_CONTRACT_PY",
    "MAGLEV_SERVICE_MEASUREMENT",
    "MAGLEV_SERVICE_DRIVE",
    "MAGLEV_SERVICE_COMMAND",
)

# How long a wait on one sample lasts before the loop looks at the stop
# conditions again.
_WAIT = 0.05
# Lock-step polls: yield the core this long, then nap (as the stack's own
# processes poll).
_YIELDING_NS = 1_000_000
_NAP_S = 100e-6

_PR_SET_PDEATHSIG = 1
_MCL_CURRENT_FUTURE = 1 | 2


def _now_ns():
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


class Stack:
    """The stack this process was started in, from its environment: its
    name, clock, contract (`contract`, the JSON; `interface`, the rig's
    controller interface; `types`, the ctypes module) and service names."""

    def __init__(self, environ=os.environ):
        missing = [v for v in _ENV if not environ.get(v)]
        if missing:
            raise SystemExit(
                "maglev_controller: %s not set: this program is a controller the stack "
                "starts; run it with `supervisor run --controller-cmd '...'`"
                % ", ".join(missing)
            )
        self.name = environ["MAGLEV_STACK"]
        self.clock = environ["MAGLEV_CLOCK"]
        self.lockstep = self.clock == "lockstep"
        self.iceoryx2_config = environ["MAGLEV_ICEORYX2_CONFIG"]
        with open(environ["MAGLEV_CONTRACT"], encoding="utf-8") as f:
            self.contract = json.load(f)
        self.interface = self.contract["interface"]
        self.settings = self.contract["settings"]
        spec = importlib.util.spec_from_file_location(
            "maglev_contract", environ["MAGLEV_CONTRACT_PY"]
        )
        self.types = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(self.types)
        self.services = {
            "measurement": environ["MAGLEV_SERVICE_MEASUREMENT"],
            "drive": environ["MAGLEV_SERVICE_DRIVE"],
            "command": environ["MAGLEV_SERVICE_COMMAND"],
        }
        payload = {s["name"]: s["payload"] for s in self.contract["services"]}
        self.measurement_type = getattr(self.types, payload[self.services["measurement"]])
        self.drive_type = getattr(self.types, payload[self.services["drive"]])
        self.command_type = getattr(self.types, payload[self.services["command"]])


class _Ports:
    """The controller's node and ports in the stack."""

    def __init__(self, stack, node_name):
        s = stack.settings
        config = iox2.config.from_file(iox2.FilePath.new(stack.iceoryx2_config))
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(node_name))
            .config(config)
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )

        def pubsub(name, payload):
            return (
                self.node.service_builder(iox2.ServiceName.new(name))
                .publish_subscribe(payload)
                .max_publishers(s["max_publishers"])
                .max_subscribers(s["max_subscribers"])
                .max_nodes(s["max_nodes"])
                .history_size(s["history_size"])
                .subscriber_max_buffer_size(s["subscriber_max_buffer_size"])
                .subscriber_max_borrowed_samples(s["subscriber_max_borrowed_samples"])
                .enable_safe_overflow(s["enable_safe_overflow"])
                .open_or_create()
            )

        def event(name):
            return (
                self.node.service_builder(iox2.ServiceName.new(name))
                .event()
                .max_notifiers(s["event_max_notifiers"])
                .max_listeners(s["event_max_listeners"])
                .max_nodes(s["max_nodes"])
                .disable_notifier_created_event()
                .disable_notifier_dropped_event()
                .disable_notifier_dead_event()
                .disable_deadline()
                .open_or_create()
            )

        names = stack.services
        buffer = 16
        self.measurements = (
            pubsub(names["measurement"], stack.measurement_type)
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
        )
        self.drives = (
            pubsub(names["drive"], stack.drive_type).subscriber_builder().buffer_size(buffer).create()
        )
        self.commands = pubsub(names["command"], stack.command_type).publisher_builder().create()
        self.listener = event(names["measurement"]).listener_builder().create()
        self.notifier = event(names["command"]).notifier_builder().create()
        self._ports = [
            self.measurements,
            self.drives,
            self.commands,
            self.listener,
            self.notifier,
        ]

    def close(self):
        for p in self._ports:
            p.delete()
        self._ports = []
        # The node goes with its last reference.
        del self.node


def _receive(subscriber, kind):
    """The next sample as a copy (the shared one released at once), or None."""
    sample = subscriber.receive()
    if sample is None:
        return None
    value = kind.from_buffer_copy(ctypes.string_at(sample.payload_ptr, ctypes.sizeof(kind)))
    sample.delete()
    return value


class _Stop:
    """Set by SIGTERM, SIGINT or the supervisor closing stdin."""

    def __init__(self):
        self.asked = False
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, self._signal)

    def _signal(self, _sig, _frame):
        self.asked = True

    def watch_stdin(self):
        def wait():
            for _ in sys.stdin:
                pass
            self.asked = True

        threading.Thread(target=wait, daemon=True).start()


def _handshake():
    """READY on stdout, then `START <epoch_ns>` from stdin."""
    print("READY", flush=True)
    line = sys.stdin.readline()
    if not line:
        # The run ended before it started: nothing to do.
        raise SystemExit(0)
    words = line.split()
    if len(words) != 2 or words[0] != "START":
        raise SystemExit("maglev_controller: expected `START <epoch_ns>` on stdin, got %r" % line)
    return int(words[1])


def _libc_dying_with_parent():
    """Asks the kernel for SIGTERM when the process that started this one
    ends; returns libc (for mlockall), or None where it cannot be loaded."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
        return libc
    except OSError:
        return None


def run(step, stack=None, node_name="controller"):
    """Answers every measurement with `step(m, drive, command)` until the
    run ends; `stack`: a `Stack()` read before (default: read now).
    Returns the number of commands sent."""
    stack = stack or Stack()
    libc = _libc_dying_with_parent()
    stop = _Stop()
    ports = _Ports(stack, node_name)
    M, D, C = stack.measurement_type, stack.drive_type, stack.command_type
    fields = {f for f, _ in C._fields_}
    sent = 0
    try:
        if not stack.lockstep and libc is not None and libc.mlockall(_MCL_CURRENT_FUTURE) != 0:
            print(
                "maglev_controller: cannot lock memory (errno %d): page faults may delay it"
                % ctypes.get_errno(),
                file=sys.stderr,
            )
        _handshake()
        stop.watch_stdin()
        drive = D()
        have_drive = False
        last = None

        def update():
            nonlocal drive, have_drive
            while True:
                d = _receive(ports.drives, D)
                if d is None:
                    return
                drive, have_drive = d, True

        def stepped(m, t_receive):
            c = C()
            c.seq = m.seq
            if "t_sim_ns" in fields:
                c.t_sim_ns = m.t_sim_ns
            c.t_sensor_sample_ns = m.t_sensor_sample_ns
            c.t_ctrl_receive_ns = t_receive
            step(m, drive, c)
            return c

        def send(c):
            nonlocal sent
            c.t_ctrl_publish_ns = _now_ns()
            ports.commands.send_copy(c)
            if not stack.lockstep:
                ports.notifier.notify()
            sent += 1

        def stopping():
            return stop.asked or drive.stop != 0 or os.getppid() == 1

        if stack.lockstep:
            idle_since = _now_ns()
            pending = None
            while not stopping():
                update()
                if pending is None:
                    pending = _receive(ports.measurements, M)
                if pending is None:
                    if _now_ns() - idle_since < _YIELDING_NS:
                        os.sched_yield()
                    else:
                        time.sleep(_NAP_S)
                    continue
                if pending.seq != (0 if last is None else last + 1):
                    pending = None
                    continue
                # The drive of this tick went out before its measurement,
                # but may still be on its way here.
                if not (have_drive and drive.tick >= pending.seq):
                    if drive.stop != 0:
                        break
                    os.sched_yield()
                    continue
                send(stepped(pending, _now_ns()))
                last, pending = pending.seq, None
                idle_since = _now_ns()
        else:
            timeout = iox2.Duration.from_secs_f64(_WAIT)
            while not stopping():
                ports.listener.timed_wait(timeout)
                t_receive = _now_ns()
                update()
                # Every new measurement is stepped, in order; the newest
                # is answered (as control-proc does).
                newest = None
                while True:
                    m = _receive(ports.measurements, M)
                    if m is None:
                        break
                    if last is None or m.seq > last:
                        newest = stepped(m, t_receive)
                        last = m.seq
                if newest is not None and not stopping():
                    send(newest)
    finally:
        ports.close()
    return sent
