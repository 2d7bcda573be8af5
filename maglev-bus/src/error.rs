//! One error type for the whole bus, so a binary can report any failure the
//! same way. Every message says what failed and what to do about it.

use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::port::notifier::NotifierNotifyError;
use iceoryx2::port::{LoanError, ReceiveError, SendError};

/// Everything that can go wrong in `maglev-bus`.
///
/// Hot-path variants (`Loan`, `Send`, `Notify`, `Receive`, `Wait`) hold the
/// iceoryx2 error by value and a `'static` topic name, so building them does
/// not allocate.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error(transparent)]
    StackName(#[from] StackNameError),

    #[error("cannot build the iceoryx2 configuration ({what}): {detail}; this is a bug in maglev-bus, please report it")]
    Config { what: &'static str, detail: String },

    #[error("cannot write the stack's iceoryx2 config file {}: {source}; check that /tmp/maglev and the stack's root are writable by this user", path.display())]
    ConfigFile {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },

    #[error("invalid node name {name:?}: {detail}; use a short ASCII name such as \"plant-proc\"")]
    NodeName { name: String, detail: String },

    #[error("cannot create iceoryx2 node {node:?} of stack {stack:?}: {detail}; check that /dev/shm and /tmp/maglev/{stack}/ are writable by this user, and clean the stack (`clean`) if an earlier run crashed")]
    NodeCreate {
        stack: String,
        node: String,
        detail: String,
    },

    #[error("cannot keep the files of stack {stack:?} to this user (mode 0600/0700): {source}; check who owns /tmp/maglev/{stack}/ and /dev/shm/mlv_{stack}.*")]
    Private {
        stack: String,
        #[source]
        source: std::io::Error,
    },

    #[error("permission denied: {} ({}); only the user who started stack {stack:?} may attach to it, run or clean it", path.display(), match owner { Some(o) => format!("owned by {o}"), None => "not this user's".to_string() })]
    AccessDenied {
        stack: String,
        path: std::path::PathBuf,
        /// Who owns what refused, when that is known.
        owner: Option<String>,
    },

    #[error("invalid service name {name:?}: {detail}; topic names are ASCII paths such as \"stats/plant\"")]
    ServiceName { name: String, detail: String },

    #[error("cannot open or create the {pattern} service {topic:?} of stack {stack:?}: {detail}; IncompatibleTypes or DoesNotSupport… means a process of another build uses this stack (stop it); HangsInCreation or a corrupted state means a crashed run left files (stop the stack and clean it)")]
    Service {
        stack: String,
        topic: &'static str,
        pattern: &'static str,
        detail: String,
    },

    #[error("cannot create the {port} of topic {topic:?}: {detail}; too many ports are attached (max {max} per service) or a dead process still holds its slots (reclaim the stack before starting it)")]
    Port {
        topic: &'static str,
        port: &'static str,
        max: usize,
        detail: String,
    },

    #[error("subscriber buffer {requested} for topic {topic:?} is out of range 1..={max}; ask for a smaller buffer")]
    BufferSize {
        topic: &'static str,
        requested: usize,
        max: usize,
    },

    #[error("cannot loan a sample on topic {topic:?}: {source}; the publisher holds too many samples or its memory is exhausted")]
    Loan {
        topic: &'static str,
        #[source]
        source: LoanError,
    },

    #[error(
        "cannot send on topic {topic:?}: {source}; a peer may have crashed, restart the stack"
    )]
    Send {
        topic: &'static str,
        #[source]
        source: SendError,
    },

    #[error("cannot notify listeners of topic {topic:?}: {source}; a peer may have crashed, restart the stack")]
    Notify {
        topic: &'static str,
        #[source]
        source: NotifierNotifyError,
    },

    #[error("cannot receive on topic {topic:?}: {source}; the publisher may have crashed, restart the stack")]
    Receive {
        topic: &'static str,
        #[source]
        source: ReceiveError,
    },

    #[error(
        "cannot wait for topic {topic:?}: {source}; the event service is broken, restart the stack"
    )]
    Wait {
        topic: &'static str,
        #[source]
        source: ListenerWaitError,
    },

    #[error("cannot list the iceoryx2 nodes of stack {stack:?}: {detail}; check the permissions of /tmp/maglev/{stack}/")]
    ListNodes { stack: String, detail: String },

    #[error("stack {stack:?} is in use by live nodes {alive:?}; stop that stack first or pick another stack name")]
    StackInUse { stack: String, alive: Vec<String> },

    #[error("stack {stack:?} is run by {}: stop it first (`supervisor stop --name {stack}`) or pick another --name", match pid { Some(p) => format!("supervisor pid {p}"), None => "another supervisor".to_string() })]
    StackLocked { stack: String, pid: Option<u32> },

    #[error("cannot take the lock of stack {stack:?}, {}: {source}; check who owns it (it must be a file of this user's, no link)", path.display())]
    Lock {
        stack: String,
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },

    #[error("cannot remove the leftovers of stack {stack:?}: {source}; remove /dev/shm/mlv_{stack}.* and /tmp/maglev/{stack}/ by hand")]
    Cleanup {
        stack: String,
        #[source]
        source: std::io::Error,
    },

    #[error("cannot {what}: {source}; {hint}")]
    Rt {
        what: String,
        #[source]
        source: std::io::Error,
        hint: &'static str,
    },

    #[error("cannot install the shutdown handler for {signal}: {source}; this should not happen on Linux")]
    Signal {
        signal: &'static str,
        #[source]
        source: std::io::Error,
    },

    #[error("command channel ({what}): {detail}; is the supervisor of this stack running?")]
    Ctl { what: &'static str, detail: String },

    #[error("invalid argument: {0}")]
    InvalidArgument(String),
}

/// Longest stack name: keeps shared-memory file names well below NAME_MAX.
pub const MAX_STACK_NAME_LEN: usize = 24;

/// Why a string is not a valid stack name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StackNameError {
    #[error("stack name is empty; use 1 to {MAX_STACK_NAME_LEN} characters of [A-Za-z0-9_-]")]
    Empty,
    #[error("stack name {name:?} has {len} characters, at most {MAX_STACK_NAME_LEN} are allowed")]
    TooLong { name: String, len: usize },
    #[error("stack name {name:?} contains {bad:?}; only [A-Za-z0-9_-] are allowed")]
    InvalidChar { name: String, bad: char },
    #[error("stack name {0:?} starts with '-', which reads as a flag; start it with a letter, digit or '_'")]
    LeadingDash(String),
}
