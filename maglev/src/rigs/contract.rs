//! The contract between a rig's stack and a controller of one's own, in
//! any language: the services a controller reads and writes, their
//! payloads' layouts and iceoryx2 type names, and the rules of the
//! exchange. It is generated from the Rust types ([`super::layout`]) and
//! printed by `supervisor contract` as JSON, as a Python ctypes module
//! and as a C header, each of which checks the layout it declares (the C
//! compiler and ctypes must agree with Rust's sizes and offsets).

use super::interface::ControllerInterface;
use super::layout::{Layout, SampleLayout};
use super::{Drive, Rig};
use serde::Serialize;
use std::fmt::Write as _;

/// The contract's version: a change of a service, a layout, a setting, a
/// variable or a rule raises it.
pub const VERSION: u32 = 2;

/// How every service of a stack is made. Whoever opens one first creates
/// it with these, and iceoryx2 refuses an opener that asks for more, or
/// for another payload: a controller of one's own opens each with these.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ServiceSettings {
    /// Publishers per service: the owner, and one spare.
    pub max_publishers: usize,
    /// Subscribers per service: the processes, the recorder, monitors.
    pub max_subscribers: usize,
    /// Nodes that may open one service.
    pub max_nodes: usize,
    /// Samples a late subscriber gets from before it came.
    pub history_size: usize,
    /// The largest buffer a subscriber may ask for: about 0.2 s at 5 kHz,
    /// for the recorder.
    pub subscriber_max_buffer_size: usize,
    /// Samples a subscriber may hold at once.
    pub subscriber_max_borrowed_samples: usize,
    /// A full subscriber buffer drops its oldest sample; no publisher waits.
    pub enable_safe_overflow: bool,
    /// Notifiers and listeners per event service.
    pub event_max_notifiers: usize,
    pub event_max_listeners: usize,
    /// Whether the event services announce notifiers created, dropped or
    /// dead, and have a deadline: they do not, so that every wake-up
    /// means that a sample was sent.
    pub event_lifecycle: bool,
}

/// The settings of every service of every stack.
pub const SERVICE_SETTINGS: ServiceSettings = ServiceSettings {
    max_publishers: 2,
    max_subscribers: 8,
    max_nodes: 20,
    history_size: 0,
    subscriber_max_buffer_size: 1024,
    subscriber_max_borrowed_samples: 2,
    enable_safe_overflow: true,
    event_max_notifiers: 16,
    event_max_listeners: 16,
    event_lifecycle: false,
};

/// One of [`ServiceSettings`], by its name in iceoryx2's builders.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Setting {
    Count(usize),
    Flag(bool),
}

impl ServiceSettings {
    /// Every setting with its name, in the order of the struct.
    pub fn entries(&self) -> [(&'static str, Setting); 10] {
        use Setting::{Count, Flag};
        [
            ("max_publishers", Count(self.max_publishers)),
            ("max_subscribers", Count(self.max_subscribers)),
            ("max_nodes", Count(self.max_nodes)),
            ("history_size", Count(self.history_size)),
            (
                "subscriber_max_buffer_size",
                Count(self.subscriber_max_buffer_size),
            ),
            (
                "subscriber_max_borrowed_samples",
                Count(self.subscriber_max_borrowed_samples),
            ),
            ("enable_safe_overflow", Flag(self.enable_safe_overflow)),
            ("event_max_notifiers", Count(self.event_max_notifiers)),
            ("event_max_listeners", Count(self.event_max_listeners)),
            ("event_lifecycle", Flag(self.event_lifecycle)),
        ]
    }
}

/// The environment the supervisor starts a controller of one's own in
/// (`run --controller-cmd`).
pub mod env {
    pub const STACK: &str = "MAGLEV_STACK";
    pub const ICEORYX2_CONFIG: &str = "MAGLEV_ICEORYX2_CONFIG";
    pub const RIG: &str = "MAGLEV_RIG";
    pub const RIG_KIND: &str = "MAGLEV_RIG_KIND";
    pub const CLOCK: &str = "MAGLEV_CLOCK";
    pub const CONTRACT_JSON: &str = "MAGLEV_CONTRACT";
    pub const CONTRACT_PYTHON: &str = "MAGLEV_CONTRACT_PY";
    pub const CONTRACT_C: &str = "MAGLEV_CONTRACT_H";
    pub const SERVICE_MEASUREMENT: &str = "MAGLEV_SERVICE_MEASUREMENT";
    pub const SERVICE_DRIVE: &str = "MAGLEV_SERVICE_DRIVE";
    pub const SERVICE_COMMAND: &str = "MAGLEV_SERVICE_COMMAND";
}

/// One variable of a controller's environment.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EnvVar {
    pub name: &'static str,
    pub what: &'static str,
}

/// Every variable of [`env`], with what it holds.
pub const ENVIRONMENT: [EnvVar; 11] = [
    EnvVar {
        name: env::STACK,
        what: "the stack's name (`--name`)",
    },
    EnvVar {
        name: env::ICEORYX2_CONFIG,
        what: "the stack's iceoryx2 configuration file, its prefix and root path: create \
               the node with it, or it joins no stack",
    },
    EnvVar {
        name: env::RIG,
        what: "the rig file the run loaded (its `--set` values applied)",
    },
    EnvVar {
        name: env::RIG_KIND,
        what: "the rig's kind",
    },
    EnvVar {
        name: env::CLOCK,
        what: "`lockstep` or `realtime`",
    },
    EnvVar {
        name: env::CONTRACT_JSON,
        what: "this contract as JSON (`supervisor contract --json`)",
    },
    EnvVar {
        name: env::CONTRACT_PYTHON,
        what: "this contract as a Python ctypes module (`--python`)",
    },
    EnvVar {
        name: env::CONTRACT_C,
        what: "this contract as a C header (`--c`)",
    },
    EnvVar {
        name: env::SERVICE_MEASUREMENT,
        what: "the measurement service's name",
    },
    EnvVar {
        name: env::SERVICE_DRIVE,
        what: "the drive service's name",
    },
    EnvVar {
        name: env::SERVICE_COMMAND,
        what: "the command service's name",
    },
];

/// One service a controller uses: a publish-subscribe service and an
/// event service of the same name, inside the stack's own iceoryx2
/// configuration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Service {
    pub name: &'static str,
    /// The payload, by its layout's name.
    pub payload: &'static str,
    /// `subscribe` or `publish`, from the controller's side.
    pub direction: &'static str,
    pub what: &'static str,
}

/// A rig's contract.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Contract {
    pub version: u32,
    pub rig: String,
    pub kind: &'static str,
    /// The rate the controller runs at, Hz.
    pub rate_hz: f64,
    /// The rate measurements come at, Hz (the rig's tick).
    pub sample_rate_hz: f64,
    pub services: Vec<Service>,
    pub settings: ServiceSettings,
    pub layouts: Vec<Layout>,
    pub environment: Vec<EnvVar>,
    /// The rules of the exchange, in words.
    pub rules: Vec<&'static str>,
    /// What the controller reads and writes, and the plant it closes the
    /// loop around (as `supervisor rig show --json` prints it).
    pub interface: ControllerInterface,
}

/// The rules every controller keeps, whatever the rig.
pub const RULES: [&str; 9] = [
    "Start: the supervisor starts a controller of one's own in control-proc's place, with the \
     environment below. Once its ports exist it prints the line READY on stdout and waits for \
     the line `START <epoch_ns>` on stdin (tick 0 on CLOCK_MONOTONIC in real time, 0 in \
     lock-step). It ends when a drive has stop != 0, when its stdin closes, or on SIGTERM; \
     killed or dead, it is restarted in real time as any child is.",
    "Its node is created with the stack's iceoryx2 configuration (the file \
     $MAGLEV_ICEORYX2_CONFIG: the stack's prefix and root path), and each service is opened \
     with the settings below and the type name of its payload.",
    "Each service has a publish-subscribe half and an event half of the same name. In real \
     time a publisher notifies the event after each sample it sends and a subscriber may wait \
     on it; in lock-step nobody notifies, every reader polls.",
    "A controller subscribes to the measurement and the drive, and publishes commands: one \
     command per measurement, its seq (and t_sim_ns, t_sensor_sample_ns) the measurement's, \
     t_ctrl_receive_ns and t_ctrl_publish_ns its own CLOCK_MONOTONIC times; the latency report \
     counts from these stamps.",
    "The drive carries the reference (reference_m) for the measurement of the same tick; a \
     controller uses the newest drive it has. In lock-step it answers every measurement in \
     order, each once it has the drive of that tick (drive.tick >= seq).",
    "The plant applies the answer to measurement k from tick k + 1 on. In lock-step the \
     supervisor starts tick k + 1 only once the answer to tick k has come; in real time the \
     plant applies the newest command it has.",
    "In real time a command older than the rig's watchdog puts the amplifier in its safe \
     state; where the command has a safe field, a non-zero value asks for it.",
    "The plant checks each command before it applies it: an output that is NaN or infinite is \
     applied as the safe state and the run records a `refused` event; the run goes on. A \
     finite output beyond its channel's range is saturated by the amplifier, as a real one's.",
    "Sizes and offsets are those of the layouts below (C layout, little-endian, naturally \
     aligned); the type name must be declared as given to open a service.",
];

/// The contract of `rig`, from its sample types and interface.
pub fn of<R: Rig>(rig: &R) -> Contract {
    let iface: ControllerInterface = rig.controller_interface();
    let (m, c, d) = (
        R::Measurement::layout(),
        R::Command::layout(),
        Drive::layout(),
    );
    Contract {
        version: VERSION,
        rig: iface.rig.clone(),
        kind: R::KIND.as_str(),
        rate_hz: iface.rate_hz,
        services: vec![
            Service {
                name: R::TOPICS.measurement,
                payload: m.name,
                direction: "subscribe",
                what: "the sensors' readings, one per tick",
            },
            Service {
                name: "drive",
                payload: d.name,
                direction: "subscribe",
                what: "the supervisor's inputs of each tick: the reference, the force, stop",
            },
            Service {
                name: R::TOPICS.command,
                payload: c.name,
                direction: "publish",
                what: "the controller's answer to each measurement",
            },
        ],
        settings: SERVICE_SETTINGS,
        layouts: vec![m, c, d],
        environment: ENVIRONMENT.to_vec(),
        rules: RULES.to_vec(),
        sample_rate_hz: 1.0 / rig.period_s(),
        interface: iface,
    }
}

impl Contract {
    /// What the module or header says of itself: the contract's version,
    /// the services and the rules, each line after the first led by
    /// `lead`.
    fn preamble(&self, flag: &str, lead: &str) -> String {
        let blank = lead.trim_end();
        let mut s = String::new();
        let _ = writeln!(
            s,
            "maglev controller contract v{} for rig '{}' ({}), generated by `supervisor \
             contract --{flag}`.\n{blank}\n{lead}Services (the stack's iceoryx2 configuration):",
            self.version, self.rig, self.kind
        );
        for sv in &self.services {
            let _ = writeln!(
                s,
                "{lead}  {:<20} {:<9} {}: {}",
                sv.name, sv.direction, sv.payload, sv.what
            );
        }
        let _ = writeln!(
            s,
            "{blank}\n{lead}Environment of a controller started by the stack:"
        );
        for v in &self.environment {
            let _ = writeln!(s, "{lead}  {:<27} {}", v.name, v.what);
        }
        let _ = writeln!(
            s,
            "{blank}\n{lead}Service settings: {}",
            self.settings_line()
        );
        let _ = writeln!(s, "{blank}\n{lead}Rules:");
        for r in &self.rules {
            let _ = writeln!(s, "{lead}  - {r}");
        }
        s
    }

    /// The service settings in one line, as iceoryx2's builders name them.
    fn settings_line(&self) -> String {
        let words: Vec<String> = self
            .settings
            .entries()
            .iter()
            .map(|(name, v)| match v {
                Setting::Count(n) => format!("{name} {n}"),
                Setting::Flag(b) => format!("{name} {b}"),
            })
            .collect();
        words.join(", ")
    }

    /// A Python module of ctypes structures, which checks its layouts
    /// against the Rust ones when imported.
    pub fn python(&self) -> String {
        let mut s = format!("\"\"\"{}", self.preamble("python", ""));
        s.push_str("\"\"\"\n\nimport ctypes\n\n");
        let _ = writeln!(s, "CONTRACT_VERSION = {}", self.version);
        let _ = writeln!(s, "RIG_KIND = {:?}", self.kind);
        let _ = writeln!(s, "CONTROL_RATE_HZ = {:?}", self.rate_hz);
        let _ = writeln!(s, "SAMPLE_RATE_HZ = {:?}", self.sample_rate_hz);
        for sv in &self.services {
            let _ = writeln!(s, "SERVICE_{} = {:?}", sv.payload.to_uppercase(), sv.name);
        }
        s.push_str("\n# How every service is opened (see the docstring).\nSETTINGS = {\n");
        for (name, v) in self.settings.entries() {
            let v = match v {
                Setting::Count(n) => n.to_string(),
                Setting::Flag(b) => if b { "True" } else { "False" }.to_string(),
            };
            let _ = writeln!(s, "    {name:?}: {v},");
        }
        s.push_str("}\n");
        for l in &self.layouts {
            let _ = writeln!(s, "\n\nclass {}(ctypes.Structure):", l.name);
            let _ = writeln!(s, "    TYPE_NAME = {:?}", l.type_name);
            // iceoryx2's Python binding names a payload by this method.
            s.push_str(
                "\n    @classmethod\n    def type_name(cls):\n        return cls.TYPE_NAME\n\n",
            );
            s.push_str("    _fields_ = [\n");
            for f in &l.fields {
                let ty = if f.len == 1 {
                    f.python.to_string()
                } else {
                    format!("{} * {}", f.python, f.len)
                };
                let _ = writeln!(s, "        ({:?}, {ty}),", f.name);
            }
            s.push_str("    ]\n");
        }
        s.push_str("\n\n# The layouts as Rust has them: size, then each field's offset.\n");
        for l in &self.layouts {
            let _ = writeln!(s, "assert ctypes.sizeof({}) == {}", l.name, l.size);
            for f in &l.fields {
                let _ = writeln!(s, "assert {}.{}.offset == {}", l.name, f.name, f.offset);
            }
        }
        s
    }

    /// A C header of the structures, which checks its layouts against
    /// the Rust ones when compiled (C11 `_Static_assert`).
    pub fn c_header(&self) -> String {
        let guard = format!("MAGLEV_CONTRACT_{}_H", self.kind.to_uppercase());
        let mut s = format!("/* {}", self.preamble("c", " * "));
        s.push_str(" */\n");
        let _ = writeln!(
            s,
            "#ifndef {guard}\n#define {guard}\n\n#include <stddef.h>\n#include <stdint.h>\n"
        );
        let _ = writeln!(s, "#define MAGLEV_CONTRACT_VERSION {}", self.version);
        let _ = writeln!(s, "#define MAGLEV_CONTROL_RATE_HZ {:?}", self.rate_hz);
        let _ = writeln!(s, "#define MAGLEV_SAMPLE_RATE_HZ {:?}", self.sample_rate_hz);
        for (name, v) in self.settings.entries() {
            let v = match v {
                Setting::Count(n) => n,
                Setting::Flag(b) => usize::from(b),
            };
            let _ = writeln!(s, "#define MAGLEV_{} {v}", name.to_uppercase());
        }
        for sv in &self.services {
            let _ = writeln!(
                s,
                "#define MAGLEV_SERVICE_{} {:?}",
                sv.payload.to_uppercase(),
                sv.name
            );
        }
        for l in &self.layouts {
            let _ = writeln!(
                s,
                "\n/* iceoryx2 type name \"{}\" */\n#define MAGLEV_TYPE_NAME_{} {:?}\ntypedef struct {} {{",
                l.type_name,
                l.name.to_uppercase(),
                l.type_name,
                l.name
            );
            for f in &l.fields {
                let dims = if f.len == 1 {
                    String::new()
                } else {
                    format!("[{}]", f.len)
                };
                let _ = writeln!(s, "    {} {}{dims};", f.c, f.name);
            }
            let _ = writeln!(s, "}} {};", l.name);
        }
        s.push_str("\n/* The layouts as Rust has them. */\n");
        for l in &self.layouts {
            let _ = writeln!(
                s,
                "_Static_assert(sizeof({}) == {}, \"size of {}\");",
                l.name, l.size, l.name
            );
            for f in &l.fields {
                let _ = writeln!(
                    s,
                    "_Static_assert(offsetof({}, {}) == {}, \"offset of {}.{}\");",
                    l.name, f.name, f.offset, l.name, f.name
                );
            }
        }
        let _ = writeln!(s, "\n#endif /* {guard} */");
        s
    }

    /// The contract as a person reads it.
    pub fn text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "maglev controller contract v{} for rig '{}' ({}), control rate {} Hz",
            self.version, self.rig, self.kind, self.rate_hz
        );
        s.push_str("services:\n");
        for sv in &self.services {
            let _ = writeln!(
                s,
                "  {:<20} {:<9} {}: {}",
                sv.name, sv.direction, sv.payload, sv.what
            );
        }
        for l in &self.layouts {
            let _ = writeln!(
                s,
                "{} (type name \"{}\", {} bytes, aligned to {}):",
                l.name, l.type_name, l.size, l.align
            );
            for f in &l.fields {
                let ty = if f.len == 1 {
                    f.c.to_string()
                } else {
                    format!("{}[{}]", f.c, f.len)
                };
                let _ = writeln!(s, "  {:>4}  {:<12} {}", f.offset, ty, f.name);
            }
        }
        s.push_str("environment of a controller started by the stack (run --controller-cmd):\n");
        for v in &self.environment {
            let _ = writeln!(s, "  {:<27} {}", v.name, v.what);
        }
        let _ = writeln!(s, "service settings: {}", self.settings_line());
        s.push_str("rules:\n");
        for r in &self.rules {
            let _ = writeln!(s, "  - {r}");
        }
        s
    }
}
