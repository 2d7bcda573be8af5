//! Topics: a publish-subscribe service paired with an event service of the
//! same name, so that a receiver can sleep until a sample arrives instead of
//! polling. iceoryx2 `ipc::Service` ports are not `Send`: create them in the
//! thread that uses them.

use std::fmt::Debug;
use std::marker::PhantomData;
use std::time::Duration;

use iceoryx2::node::Node;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::error::BusError;
use crate::samples::{Drive, LoopStats, Telemetry};
use crate::stack::StackName;

// The settings every service is made with: the controller contract's
// (`maglev::rigs::contract`), which a controller of one's own opens with.
const SETTINGS: maglev::rigs::contract::ServiceSettings = maglev::rigs::contract::SERVICE_SETTINGS;
// The event builder below turns the lifecycle events off.
const _: () = assert!(!SETTINGS.event_lifecycle);
/// Publishers per topic: the owner, plus one spare (supervisor, tests).
pub const MAX_PUBLISHERS: usize = SETTINGS.max_publishers;
/// Subscribers per topic: the processes, the recorder and a few monitors.
pub const MAX_SUBSCRIBERS: usize = SETTINGS.max_subscribers;
/// Nodes that may open one service.
pub const MAX_NODES: usize = SETTINGS.max_nodes;
/// Service-level subscriber buffer limit. It is part of the service's
/// identity (every opener must ask for no more than the creator), so it is
/// one constant, sized for the supervisor's recorder: ~0.2 s at 5 kHz.
pub const SUBSCRIBER_MAX_BUFFER: usize = SETTINGS.subscriber_max_buffer_size;
/// Samples a subscriber may hold at once; `Rx` copies out and releases at
/// once, so one is used, the other is slack.
pub const SUBSCRIBER_MAX_BORROWED: usize = SETTINGS.subscriber_max_borrowed_samples;
/// Event ports per topic: every process may notify and listen.
pub const EVENT_MAX_NOTIFIERS: usize = SETTINGS.event_max_notifiers;
/// See [`EVENT_MAX_NOTIFIERS`].
pub const EVENT_MAX_LISTENERS: usize = SETTINGS.event_max_listeners;

/// What a sample type must be to cross the bus: fixed size, `Copy`, and
/// marked `ZeroCopySend` (`#[repr(C)]`, no pointers).
pub trait BusPayload: Debug + Copy + ZeroCopySend + 'static {}
impl<T: Debug + Copy + ZeroCopySend + 'static> BusPayload for T {}

/// A topic name bound to its sample type, so that a publisher and a
/// subscriber cannot disagree about the type at compile time.
pub struct Topic<T> {
    name: &'static str,
    /// The service's largest subscriber buffer. Every publisher reserves
    /// shared memory for it, per subscriber: keep it small for big samples.
    max_buffer: usize,
    _type: PhantomData<fn() -> T>,
}

impl<T> Topic<T> {
    /// A topic of your own (tests, tools); the stack's are the constants
    /// below. Subscribers may buffer up to [`SUBSCRIBER_MAX_BUFFER`].
    pub const fn new(name: &'static str) -> Self {
        Self::with_max_buffer(name, SUBSCRIBER_MAX_BUFFER)
    }

    /// A topic whose subscribers buffer at most `max_buffer` samples.
    pub const fn with_max_buffer(name: &'static str, max_buffer: usize) -> Self {
        Self {
            name,
            max_buffer,
            _type: PhantomData,
        }
    }

    pub const fn max_buffer(&self) -> usize {
        self.max_buffer
    }

    pub const fn name(&self) -> &'static str {
        self.name
    }
}

impl<T> Clone for Topic<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Topic<T> {}
impl<T> Debug for Topic<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Topic({:?})", self.name)
    }
}

/// Supervisor → plant, controller: inputs per tick.
pub const DRIVE: Topic<Drive> = Topic::new("drive");
/// Each child → supervisor: its loop statistics, a few times a second.
/// One topic per process, because a topic admits two publishers.
/// Their samples are 80 kB: a buffer of 4 keeps each publisher's shared
/// memory near 1 MB instead of 80 MB per subscriber.
pub const PLANT_STATS: Topic<LoopStats> = Topic::with_max_buffer("stats/plant", 4);
pub const SENSOR_STATS: Topic<LoopStats> = Topic::with_max_buffer("stats/sensor", 4);
pub const CONTROL_STATS: Topic<LoopStats> = Topic::with_max_buffer("stats/control", 4);
/// Supervisor → controller: the controller file to switch to.
pub const CONTROLLER_SWITCH: Topic<crate::samples::ControllerSwitch> =
    Topic::with_max_buffer("controller/switch", 4);
/// Supervisor → monitors: decimated telemetry. A monitor's buffer is small
/// and overflows safely: a slow or stopped monitor loses samples, the
/// supervisor never waits for it.
pub const TELEMETRY: Topic<Telemetry> = Topic::with_max_buffer("telemetry", 64);

/// Why [`Rx::wait`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// A publisher notified, or samples are pending.
    Notified,
    /// Nothing arrived within the timeout.
    TimedOut,
    /// A signal (SIGTERM/SIGINT) interrupted the wait: check for shutdown.
    Interrupted,
}

/// One process's iceoryx2 node in one stack.
pub struct BusNode {
    node: Node<ipc::Service>,
    stack: StackName,
}

impl BusNode {
    /// Creates the node `name` (e.g. "plant-proc") in `stack`.
    ///
    /// iceoryx2's own signal handling is disabled: [`crate::signals`] owns
    /// SIGTERM/SIGINT. The stack's files stay this user's alone (see
    /// [`crate::stack::prepare_root`] and [`crate::stack::make_private`]).
    pub fn new(stack: &StackName, name: &str) -> Result<Self, BusError> {
        let cfg = stack.iceoryx2_config()?;
        let node_name = NodeName::new(name).map_err(|e| BusError::NodeName {
            name: name.to_string(),
            detail: format!("{e:?}"),
        })?;
        let private = |source| BusError::Private {
            stack: stack.to_string(),
            source,
        };
        crate::stack::prepare_root(stack).map_err(private)?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&cfg)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| BusError::NodeCreate {
                stack: stack.to_string(),
                node: name.to_string(),
                detail: format!("{e:?}"),
            })?;
        crate::stack::make_private(stack).map_err(private)?;
        Ok(Self {
            node,
            stack: stack.clone(),
        })
    }

    pub fn stack(&self) -> &StackName {
        &self.stack
    }

    /// The raw iceoryx2 node, for services this crate does not wrap.
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// A publisher on `topic`; every send also wakes the topic's listeners.
    pub fn publisher<T: BusPayload>(&self, topic: Topic<T>) -> Result<Tx<T>, BusError> {
        let service = self.pubsub(topic)?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(|e| port_error(topic.name, "publisher", MAX_PUBLISHERS, e))?;
        let event = self.event(topic)?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| port_error(topic.name, "notifier", EVENT_MAX_NOTIFIERS, e))?;
        Ok(Tx {
            publisher,
            notifier,
            wakes_listeners: true,
            topic: topic.name,
        })
    }

    /// A subscriber on `topic` that keeps up to `buffer` unread samples
    /// (1..=[`SUBSCRIBER_MAX_BUFFER`]); when full, the oldest is dropped.
    pub fn subscriber<T: BusPayload>(
        &self,
        topic: Topic<T>,
        buffer: usize,
    ) -> Result<Rx<T>, BusError> {
        if buffer == 0 || buffer > topic.max_buffer {
            return Err(BusError::BufferSize {
                topic: topic.name,
                requested: buffer,
                max: topic.max_buffer,
            });
        }
        let service = self.pubsub(topic)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|e| port_error(topic.name, "subscriber", MAX_SUBSCRIBERS, e))?;
        let event = self.event(topic)?;
        let listener = event
            .listener_builder()
            .create()
            .map_err(|e| port_error(topic.name, "listener", EVENT_MAX_LISTENERS, e))?;
        Ok(Rx {
            subscriber,
            listener,
            topic: topic.name,
        })
    }

    fn service_name(&self, topic: &'static str) -> Result<ServiceName, BusError> {
        ServiceName::new(topic).map_err(|e| BusError::ServiceName {
            name: topic.to_string(),
            detail: format!("{e:?}"),
        })
    }

    /// Opens or creates the pub/sub half; every process passes the same
    /// settings, so whoever comes first creates what the others expect.
    fn pubsub<T: BusPayload>(
        &self,
        topic: Topic<T>,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
        BusError,
    > {
        let name = self.service_name(topic.name)?;
        self.node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .history_size(SETTINGS.history_size)
            .subscriber_max_buffer_size(topic.max_buffer)
            .subscriber_max_borrowed_samples(SUBSCRIBER_MAX_BORROWED)
            .enable_safe_overflow(SETTINGS.enable_safe_overflow)
            .open_or_create()
            .map_err(|e| BusError::Service {
                stack: self.stack.to_string(),
                topic: topic.name,
                pattern: "publish-subscribe",
                detail: format!("{e:?}"),
            })
    }

    /// Opens or creates the event half. Notifier created/dropped/dead events
    /// are off so that every wake-up means "a sample was sent".
    fn event<T>(
        &self,
        topic: Topic<T>,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, BusError> {
        let name = self.service_name(topic.name)?;
        self.node
            .service_builder(&name)
            .event()
            .max_notifiers(EVENT_MAX_NOTIFIERS)
            .max_listeners(EVENT_MAX_LISTENERS)
            .max_nodes(MAX_NODES)
            .disable_notifier_created_event()
            .disable_notifier_dropped_event()
            .disable_notifier_dead_event()
            .disable_deadline()
            .open_or_create()
            .map_err(|e| BusError::Service {
                stack: self.stack.to_string(),
                topic: topic.name,
                pattern: "event",
                detail: format!("{e:?}"),
            })
    }
}

fn port_error(topic: &'static str, port: &'static str, max: usize, e: impl Debug) -> BusError {
    BusError::Port {
        topic,
        port,
        max,
        detail: format!("{e:?}"),
    }
}

/// Sending end of a topic.
pub struct Tx<T: BusPayload> {
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
    /// Whether a send notifies the topic's event: off for receivers that
    /// poll ([`Rx::poll`]), which saves the notify's system call.
    wakes_listeners: bool,
    topic: &'static str,
}

impl<T: BusPayload> Tx<T> {
    /// A sender that does not wake sleeping receivers: for topics whose
    /// receivers all [`Rx::poll`] (lock-step, where exactly one process
    /// works at a time and a wake-up through the kernel would cost more
    /// than the work of a tick).
    pub fn without_wakeups(mut self) -> Self {
        self.wakes_listeners = false;
        self
    }

    /// Copies `value` into shared memory, delivers it, then wakes listeners
    /// (unless made [`Tx::without_wakeups`]). Returns how many subscribers
    /// it reached. Does not allocate.
    pub fn send(&self, value: &T) -> Result<usize, BusError> {
        let topic = self.topic;
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|source| BusError::Loan { topic, source })?;
        let reached = sample
            .write_payload(*value)
            .send()
            .map_err(|source| BusError::Send { topic, source })?;
        if self.wakes_listeners {
            self.notifier
                .notify()
                .map_err(|source| BusError::Notify { topic, source })?;
        }
        Ok(reached)
    }

    pub fn topic(&self) -> &'static str {
        self.topic
    }
}

/// Receiving end of a topic. Every read copies the sample out and releases
/// it at once, so a slow reader never holds publisher memory.
pub struct Rx<T: BusPayload> {
    subscriber: Subscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
    topic: &'static str,
}

/// Polls `ready` until it says true ([`Wake::Notified`]), `timeout`
/// passes or shutdown is requested, without sleeping in the kernel at
/// first: it spins for `spin` (a process alone on its core), then yields
/// the core between polls until [`POLL_YIELDING`], then naps between
/// them. For lock-step, where exactly one process works at a
/// time and what it waits for comes within microseconds: a yield lets the
/// process that makes it have the core, where a wake-up through the
/// kernel would cost more than the tick's work.
pub fn poll_until<E>(
    timeout: Duration,
    spin: Duration,
    mut ready: impl FnMut() -> Result<bool, E>,
) -> Result<Wake, E> {
    let start = std::time::Instant::now();
    let mut polls = 0u32;
    let mut spinning = !spin.is_zero();
    loop {
        if crate::signals::shutdown_requested() {
            return Ok(Wake::Interrupted);
        }
        if ready()? {
            return Ok(Wake::Notified);
        }
        // The clock is read every few polls: a yield is shorter.
        polls = polls.wrapping_add(1);
        if polls % 8 != 1 {
            if spinning {
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
            continue;
        }
        let waited = start.elapsed();
        spinning = spinning && waited < spin;
        if waited >= timeout {
            return Ok(if crate::signals::poll_shutdown() {
                Wake::Interrupted
            } else {
                Wake::TimedOut
            });
        }
        if spinning {
            std::hint::spin_loop();
        } else if waited < POLL_YIELDING {
            std::thread::yield_now();
        } else {
            std::thread::sleep(POLL_NAP);
        }
    }
}

/// How long [`poll_until`] yields between polls before it naps: longer than
/// any lock-step tick's work, so that naps only happen while a process is
/// stopped or the host stalls.
pub const POLL_YIELDING: Duration = Duration::from_millis(2);
/// [`poll_until`]'s nap between polls after [`POLL_YIELDING`].
const POLL_NAP: Duration = Duration::from_micros(200);

/// Upper bound on event-drain rounds, so a publisher notifying faster than we
/// drain cannot keep `wait` busy.
const MAX_DRAIN_ROUNDS: usize = 16;

impl<T: BusPayload> Rx<T> {
    /// The oldest pending sample, if any.
    pub fn try_recv(&self) -> Result<Option<T>, BusError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
            Ok(None) => Ok(None),
            Err(source) => Err(BusError::Receive {
                topic: self.topic,
                source,
            }),
        }
    }

    /// Drains everything pending and returns the newest (`None` if nothing
    /// was pending): what a control loop wants.
    pub fn latest(&self) -> Result<Option<T>, BusError> {
        let mut newest = None;
        while let Some(v) = self.try_recv()? {
            newest = Some(v);
        }
        Ok(newest)
    }

    /// Visits every pending sample in order (recorders); returns how many.
    pub fn drain(&self, mut visit: impl FnMut(&T)) -> Result<usize, BusError> {
        let mut n = 0;
        loop {
            match self.subscriber.receive() {
                Ok(Some(sample)) => {
                    visit(sample.payload());
                    n += 1;
                }
                Ok(None) => return Ok(n),
                Err(source) => {
                    return Err(BusError::Receive {
                        topic: self.topic,
                        source,
                    })
                }
            }
        }
    }

    /// Sleeps until a publisher notifies, `timeout` passes, or a signal
    /// arrives. Returns at once when samples are already pending or shutdown
    /// was requested. Consumes the pending events so the next call blocks
    /// again instead of spinning.
    pub fn wait(&self, timeout: Duration) -> Result<Wake, BusError> {
        if crate::signals::shutdown_requested() {
            return Ok(Wake::Interrupted);
        }
        if self.has_samples() {
            self.drain_events()?;
            return Ok(Wake::Notified);
        }
        match self.listener.timed_wait(|_| {}, timeout) {
            // Timeouts and interruptions are rare: the place to ask iceoryx2
            // whether a termination signal went to its handler.
            Ok(0) if crate::signals::poll_shutdown() => Ok(Wake::Interrupted),
            Ok(0) => Ok(Wake::TimedOut),
            Ok(_) => {
                self.drain_events()?;
                Ok(Wake::Notified)
            }
            // Another signal (not SIGTERM/SIGINT) is only a spurious wake-up.
            Err(ListenerWaitError::InterruptSignal) if crate::signals::poll_shutdown() => {
                Ok(Wake::Interrupted)
            }
            Err(ListenerWaitError::InterruptSignal) => Ok(Wake::TimedOut),
            Err(source) => Err(BusError::Wait {
                topic: self.topic,
                source,
            }),
        }
    }

    /// Waits for a sample by polling ([`poll_until`]), for senders made
    /// [`Tx::without_wakeups`]. Returns as [`Rx::wait`] does.
    pub fn poll(&self, timeout: Duration) -> Result<Wake, BusError> {
        poll_until(timeout, Duration::ZERO, || {
            Ok::<_, BusError>(self.has_samples())
        })
    }

    /// Whether a sample is pending. A connection failure here surfaces on
    /// the next receive: until then it counts as nothing pending.
    pub fn has_samples(&self) -> bool {
        self.subscriber.has_samples().unwrap_or(false)
    }

    fn drain_events(&self) -> Result<(), BusError> {
        for _ in 0..MAX_DRAIN_ROUNDS {
            match self.listener.try_wait(|_| {}) {
                Ok(0) => return Ok(()),
                Ok(_) => {}
                // The next wait reports it.
                Err(ListenerWaitError::InterruptSignal) => return Ok(()),
                Err(source) => {
                    return Err(BusError::Wait {
                        topic: self.topic,
                        source,
                    })
                }
            }
        }
        Ok(())
    }

    /// This subscriber's buffer size.
    pub fn buffer_size(&self) -> usize {
        self.subscriber.buffer_size()
    }

    pub fn topic(&self) -> &'static str {
        self.topic
    }
}

/// Lets iceoryx2 itself say only errors (`IOX2_LOG_LEVEL` still
/// overrides). Its warnings are about what this stack does on purpose: a
/// stack's files removed under a live node when the stack stops, and the
/// clean-up of a dead node caught half created or half torn down (the
/// nodes clean up after dead ones as they start and stop), for which it
/// falls back to its default config and warns that no config file was
/// loaded. Every process of the stack calls it first.
pub fn quiet_iceoryx2() {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
}
