//! The transport between the processes of a run, over iceoryx2 shared memory. It moves
//! fixed-size `#[repr(C)]` records and byte snapshots and knows nothing of what they mean.
//!
//! Three kinds of channel, all scoped to one run:
//! - a *stream* (publish–subscribe, lossless): many senders, one receiver. A full buffer
//!   makes the sender wait (it sleeps, it never overwrites), and every send wakes the
//!   receiver through an event service, so nobody spins;
//! - a *signal* (event): a one-way doorbell, used to acknowledge records;
//! - a *snapshot* board (publish–subscribe, lossy, history 1): the latest state for any
//!   number of readers that come and go without slowing the writer.
//!
//! Each run gets its own iceoryx2 `Config` (prefix and root path from the run id): runs,
//! their node lists and their clean-up never meet, not even parallel test processes.

use anyhow::{Context, Result, anyhow, bail};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut::SampleMut;
use std::fmt::Debug;
use std::time::{Duration, Instant};

/// How long a sender waits for its receiver to appear before giving up.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(20);

/// This user's own folder for the bookkeeping of runs: `/tmp/usf-UID`, mode 0700, or the
/// folder `USF_PRIVATE_DIR` names (a test's, whose runs no other usf of the machine then
/// scans or frees). Each user has one, so runs of different users never share (or fight
/// over) a folder, and nobody sees another user's runs. A folder of that name that is not
/// the user's own, or that others may enter, is refused rather than used.
pub fn private_dir() -> Result<std::path::PathBuf> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
    // SAFETY: getuid has no preconditions and cannot fail.
    let uid = unsafe { libc::getuid() };
    let dir = match std::env::var_os("USF_PRIVATE_DIR") {
        Some(d) if !d.is_empty() => std::path::PathBuf::from(d),
        _ => std::path::PathBuf::from(format!("/tmp/usf-{uid}")),
    };
    match std::fs::DirBuilder::new().mode(0o700).create(&dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(e).with_context(|| format!("cannot create {}", dir.display())),
    }
    let meta = std::fs::symlink_metadata(&dir)
        .with_context(|| format!("cannot inspect {}", dir.display()))?;
    if !meta.is_dir() || meta.uid() != uid {
        bail!(
            "{} is not a folder of this user (uid {uid}): someone else made it; remove it to run",
            dir.display()
        );
    }
    if meta.permissions().mode() & 0o077 != 0 {
        bail!(
            "{} can be entered by other users (mode {:o}); `chmod 700` it to run",
            dir.display(),
            meta.permissions().mode() & 0o777
        );
    }
    Ok(dir)
}

/// Where a run's shared-memory bookkeeping lives.
pub fn root_path(run: &str) -> Result<String> {
    Ok(format!("{}/{run}/", private_dir()?.display()))
}

/// The iceoryx2 `Config` of run `run`: its own prefix and root path.
fn config_of(run: &str) -> Result<Config> {
    let mut config = Config::default();
    config.global.prefix = FileName::new(format!("usf{run}_").as_bytes())
        .map_err(|e| anyhow!("run id {run:?} is not a valid file name prefix: {e:?}"))?;
    config.global.set_root_path(
        &Path::new(root_path(run)?.as_bytes())
            .map_err(|e| anyhow!("bad iceoryx2 root path: {e:?}"))?,
    );
    Ok(config)
}

/// What [`remove_dead_nodes`] found among a run's nodes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Nodes {
    /// Dead nodes whose resources iceoryx2 removed (their services' segments, their ports'
    /// connections, the node's own files).
    pub removed: u32,
    /// Dead nodes it could not clean up, and nodes whose state it could not tell.
    pub failed: u32,
    /// Nodes whose process still lives (a worker outliving its coordinator by the half
    /// second it takes to notice).
    pub alive: u32,
}

/// Removes, through iceoryx2's own bookkeeping (`Node::list`, `NodeState::Dead`), what the
/// dead nodes of run `run` left: a process killed with SIGKILL never drops its node, and
/// only iceoryx2 knows every segment and connection the node held. A run that never
/// existed, or whose folder is gone, has no nodes.
pub fn remove_dead_nodes(run: &str) -> Result<Nodes> {
    set_log_level_from_env_or(LogLevel::Error);
    let config = config_of(run)?;
    let mut nodes = Nodes::default();
    if !std::path::Path::new(&root_path(run)?).exists() {
        return Ok(nodes);
    }
    Node::<ipc::Service>::list(&config, |state| {
        match state {
            NodeState::Alive(_) => nodes.alive += 1,
            NodeState::Dead(view) => match view.try_remove_stale_resources() {
                Ok(()) => nodes.removed += 1,
                Err(_) => nodes.failed += 1,
            },
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => nodes.failed += 1,
        }
        CallbackProgression::Continue
    })
    .map_err(|e| anyhow!("cannot list the iceoryx2 nodes of run {run}: {e:?}"))?;
    Ok(nodes)
}

/// A process's membership in one run.
pub struct Bus {
    node: Node<ipc::Service>,
    run: String,
}

impl Bus {
    /// Joins run `run` (letters, digits, `-` and `_` only).
    pub fn join(run: &str) -> Result<Bus> {
        if run.is_empty()
            || !run
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            bail!("run id {run:?} must be letters, digits, '-' or '_'");
        }
        set_log_level_from_env_or(LogLevel::Error);
        let config = config_of(run)?;
        let node = NodeBuilder::new()
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| anyhow!("cannot create the iceoryx2 node of run {run}: {e:?}"))?;
        make_management_private(&config)?;
        Ok(Bus {
            node,
            run: run.to_string(),
        })
    }

    fn name(&self, what: &str) -> Result<ServiceName> {
        let name = format!("usf/{}/{what}", self.run);
        ServiceName::new(&name).map_err(|e| anyhow!("bad service name {name}: {e:?}"))
    }

    /// The receiving end of a lossless stream (create it before any sender exists).
    pub fn stream_receiver<T: Debug + ZeroCopySend + 'static>(
        &self,
        what: &str,
        max_senders: usize,
        buffer: usize,
    ) -> Result<StreamReceiver<T>> {
        // The listener first: a wake-up sent between subscriber and listener creation would
        // otherwise be lost.
        let listener = self.signal_listener(&format!("{what}/wake"))?;
        let service = self
            .node
            .service_builder(&self.name(what)?)
            .publish_subscribe::<T>()
            .enable_safe_overflow(false)
            .subscriber_max_buffer_size(buffer)
            .history_size(0)
            .max_subscribers(1)
            .max_publishers(max_senders)
            .max_nodes(max_senders + 8)
            .create()
            .map_err(|e| anyhow!("cannot create stream {what}: {e:?}"))?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|e| anyhow!("cannot subscribe to stream {what}: {e:?}"))?;
        Ok(StreamReceiver {
            listener,
            subscriber,
        })
    }

    /// A sending end of a lossless stream; waits until the receiver is connected.
    pub fn stream_sender<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        what: &str,
    ) -> Result<StreamSender<T>> {
        let service = self
            .node
            .service_builder(&self.name(what)?)
            .publish_subscribe::<T>()
            .open()
            .map_err(|e| anyhow!("cannot open stream {what} (is the run alive?): {e:?}"))?;
        let publisher = service
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .max_loaned_samples(2)
            .create()
            .map_err(|e| anyhow!("cannot publish on stream {what}: {e:?}"))?;
        let start = Instant::now();
        // A sample sent before the subscriber's side of the connection exists is dropped
        // with Ok(0): connect first.
        while service.dynamic_config().number_of_subscribers() == 0 {
            if start.elapsed() > CONNECT_TIMEOUT {
                bail!("stream {what} has no receiver after {CONNECT_TIMEOUT:?}");
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        publisher
            .update_connections()
            .map_err(|e| anyhow!("cannot connect to stream {what}: {e:?}"))?;
        let wake = self.signal_notifier(&format!("{what}/wake"))?;
        Ok(StreamSender {
            publisher,
            wake,
            what: what.to_string(),
            resends: std::cell::Cell::new(0),
        })
    }

    /// The listening end of a signal.
    pub fn signal_listener(&self, what: &str) -> Result<SignalListener> {
        let service = self
            .node
            .service_builder(&self.name(what)?)
            .event()
            .open_or_create()
            .map_err(|e| anyhow!("cannot create signal {what}: {e:?}"))?;
        let listener = service
            .listener_builder()
            .create()
            .map_err(|e| anyhow!("cannot listen to signal {what}: {e:?}"))?;
        Ok(SignalListener { listener })
    }

    /// The ringing end of a signal.
    pub fn signal_notifier(&self, what: &str) -> Result<SignalNotifier> {
        let service = self
            .node
            .service_builder(&self.name(what)?)
            .event()
            .open_or_create()
            .map_err(|e| anyhow!("cannot open signal {what}: {e:?}"))?;
        let notifier = service
            .notifier_builder()
            .create()
            .map_err(|e| anyhow!("cannot notify on signal {what}: {e:?}"))?;
        Ok(SignalNotifier { notifier })
    }

    /// The writer of a snapshot board holding up to `max_len` bytes.
    pub fn snapshot_writer(&self, what: &str, max_len: usize) -> Result<SnapshotWriter> {
        let service = self
            .node
            .service_builder(&self.name(what)?)
            .publish_subscribe::<[u8]>()
            .enable_safe_overflow(true)
            .history_size(1)
            .subscriber_max_buffer_size(1)
            .max_publishers(1)
            .max_subscribers(32)
            .max_nodes(40)
            .create()
            .map_err(|e| anyhow!("cannot create snapshot board {what}: {e:?}"))?;
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(max_len)
            .create()
            .map_err(|e| anyhow!("cannot write snapshot board {what}: {e:?}"))?;
        Ok(SnapshotWriter { publisher, max_len })
    }

    /// A reader of a snapshot board.
    pub fn snapshot_reader(&self, what: &str) -> Result<SnapshotReader> {
        let service = self
            .node
            .service_builder(&self.name(what)?)
            .publish_subscribe::<[u8]>()
            .open()
            .map_err(|e| anyhow!("no snapshot board {what} (has the run ended?): {e:?}"))?;
        let subscriber = service
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow!("cannot read snapshot board {what}: {e:?}"))?;
        Ok(SnapshotReader { subscriber })
    }
}

/// Receives records from all senders of a stream.
pub struct StreamReceiver<T: Debug + ZeroCopySend + 'static> {
    listener: SignalListener,
    subscriber: Subscriber<ipc::Service, T, ()>,
}

impl<T: Debug + ZeroCopySend + 'static> StreamReceiver<T> {
    /// The next record, if one is waiting.
    pub fn try_receive(&self) -> Result<Option<Sample<ipc::Service, T, ()>>> {
        self.subscriber
            .receive()
            .map_err(|e| anyhow!("stream receive failed: {e:?}"))
    }

    /// Sleeps until a sender rings or `timeout` passes.
    pub fn wait(&self, timeout: Duration) -> Result<()> {
        self.listener.wait(timeout).map(|_| ())
    }
}

/// Sends records on a stream: loan a record in shared memory, fill it in place, send it.
pub struct StreamSender<T: Debug + ZeroCopySend + 'static> {
    publisher: Publisher<ipc::Service, T, ()>,
    wake: SignalNotifier,
    what: String,
    resends: std::cell::Cell<u64>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> StreamSender<T> {
    /// A record in shared memory, initialised to `init`.
    pub fn loan(&self, init: T) -> Result<SampleMut<ipc::Service, T, ()>> {
        Ok(self
            .publisher
            .loan_uninit()
            .map_err(|e| anyhow!("cannot loan a record on stream {}: {e:?}", self.what))?
            .write_payload(init))
    }

    /// Delivers a record (waiting while the receiver's buffer is full) and rings.
    ///
    /// Even a blocking send can return Ok(0) without delivering: seen under load, when the
    /// sender's list of chunks in use is full because the receiver has not yet returned
    /// them. Such a record is sent again (a copy: the loan is gone), so nothing is lost.
    pub fn send(&self, record: SampleMut<ipc::Service, T, ()>) -> Result<()> {
        let copy = *record.payload();
        let fail = |e| anyhow!("send on stream {} failed: {e:?}", self.what);
        let mut delivered = record.send().map_err(fail)?;
        let start = Instant::now();
        while delivered == 0 {
            if start.elapsed() > CONNECT_TIMEOUT {
                bail!(
                    "stream {}: no receiver took a record for {CONNECT_TIMEOUT:?}",
                    self.what
                );
            }
            self.resends.set(self.resends.get() + 1);
            std::thread::sleep(Duration::from_micros(200));
            let _ = self.publisher.update_connections();
            delivered = self.publisher.send_copy(copy).map_err(fail)?;
        }
        self.wake.ring()
    }

    /// Records sent again after an undelivered send.
    pub fn resends(&self) -> u64 {
        self.resends.get()
    }
}

/// Waits for a signal.
pub struct SignalListener {
    listener: Listener<ipc::Service>,
}

impl SignalListener {
    /// Sleeps until rung or `timeout`; returns how many times it was rung meanwhile.
    pub fn wait(&self, timeout: Duration) -> Result<u64> {
        let mut count = 0;
        self.listener
            .timed_wait(|a| count += a.count, timeout)
            .map_err(|e| anyhow!("waiting for a signal failed: {e:?}"))?;
        Ok(count)
    }
}

/// Rings a signal.
pub struct SignalNotifier {
    notifier: Notifier<ipc::Service>,
}

impl SignalNotifier {
    /// Rings every listener; it is not an error if nobody listens.
    pub fn ring(&self) -> Result<()> {
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(|e| anyhow!("notify failed: {e:?}"))
    }

    /// Rings and reports how many listeners heard it.
    pub fn ring_counted(&self) -> Result<usize> {
        self.notifier
            .notify()
            .map_err(|e| anyhow!("notify failed: {e:?}"))
    }
}

/// Writes snapshots; readers see the latest.
pub struct SnapshotWriter {
    publisher: Publisher<ipc::Service, [u8], ()>,
    max_len: usize,
}

impl SnapshotWriter {
    pub fn write(&self, bytes: &[u8]) -> Result<()> {
        if bytes.len() > self.max_len {
            bail!(
                "snapshot of {} bytes exceeds the board's {} bytes",
                bytes.len(),
                self.max_len
            );
        }
        let sample = self
            .publisher
            .loan_slice_uninit(bytes.len())
            .map_err(|e| anyhow!("cannot loan a snapshot: {e:?}"))?
            .write_from_slice(bytes);
        sample
            .send()
            .map(|_| ())
            .map_err(|e| anyhow!("snapshot send failed: {e:?}"))
    }
}

/// Reads snapshots.
pub struct SnapshotReader {
    subscriber: Subscriber<ipc::Service, [u8], ()>,
}

impl SnapshotReader {
    /// The newest snapshot that arrives within `timeout`.
    pub fn latest(&self, timeout: Duration) -> Result<Option<Vec<u8>>> {
        let start = Instant::now();
        loop {
            let mut newest = None;
            while let Some(s) = self
                .subscriber
                .receive()
                .map_err(|e| anyhow!("snapshot receive failed: {e:?}"))?
            {
                newest = Some(s.payload().to_vec());
            }
            if newest.is_some() || start.elapsed() >= timeout {
                return Ok(newest);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// Takes group and other access off the run's node-management segment.
///
/// iceoryx2 0.10 creates that segment (`/dev/shm/PREFIXnode.0_10_0.global_mgmt`, a counter
/// from which each node of the domain draws its id) with `enable_global_access(true)`
/// hard-coded, and sets its mode with fchmod after creating it, so neither its `Config` nor
/// the umask reaches it: it is left 0666, where every other segment of the run is 0600. A
/// run's domain is this user's alone (its prefix and root path name the run), so nothing
/// else needs the segment: every node of the run, on joining, makes it 0600 again (the
/// first one, the coordinator, as soon as it is created). Opened through its
/// descriptor, without following links, and only if it is this user's.
fn make_management_private(config: &Config) -> Result<()> {
    use std::os::unix::fs::{MetadataExt, OpenOptionsExt, PermissionsExt};
    let prefix = config.global.prefix.to_string();
    let suffix = config.global.node.global_mgmt_suffix.to_string();
    // SAFETY: getuid has no preconditions and cannot fail.
    let uid = unsafe { libc::getuid() };
    let dir = std::fs::read_dir("/dev/shm").context("cannot list /dev/shm")?;
    for entry in dir.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if !(name.starts_with(&prefix) && name.ends_with(&suffix)) {
            continue;
        }
        let path = entry.path();
        let file = match std::fs::OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_NOFOLLOW)
            .open(&path)
        {
            Ok(f) => f,
            // Removed meanwhile by the run's own clean-up.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => return Err(e).with_context(|| format!("cannot open {}", path.display())),
        };
        let meta = file
            .metadata()
            .with_context(|| format!("cannot inspect {}", path.display()))?;
        if meta.uid() != uid {
            bail!(
                "{} belongs to uid {}, not to this user (uid {uid}): another user made it; remove it to run",
                path.display(),
                meta.uid()
            );
        }
        if meta.permissions().mode() & 0o077 != 0 {
            file.set_permissions(std::fs::Permissions::from_mode(0o600))
                .with_context(|| format!("cannot make {} private", path.display()))?;
        }
    }
    Ok(())
}

/// Removes what a finished run left in shared memory and on disk (iceoryx2 keeps a small
/// global management segment per prefix alive after its last node is gone).
pub fn remove_run(run: &str) -> Result<()> {
    let prefix = format!("usf{run}_");
    if let Ok(dir) = std::fs::read_dir("/dev/shm") {
        for e in dir.flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    let root = root_path(run)?;
    match std::fs::remove_dir_all(&root) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e).with_context(|| format!("cannot remove {root}")),
    }
}
