//! The iceoryx2 edge of the frame contract: a publisher that loans a frame slice, lets the
//! caller fill it in place and notifies the event service; a subscriber that waits on a
//! WaitSet (≤ 5 ms) and drains every frame straight from shared memory. Signal handling is
//! disabled everywhere so that the daemon, not iceoryx2, owns SIGINT/SIGTERM.
//!
//! Beyond frames.md, and harmless to parties that do not know it: our subscriber, having
//! taken the frames that arrived, notifies the same event service with event id
//! `CONSUMED`. A stepped camera (camsim in tests) waits for that before it renders the
//! next frame, so camera and daemon run in lock-step across processes and no frame is lost
//! however slow the machine. A camera that never listens is not slowed; a stepped camera
//! facing a subscriber that never says so falls back to its own pace.

use super::{FrameCounters, FrameGate, FrameHeader, FrameView};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// The longest a subscriber waits on the event service before it drains anyway.
pub const MAX_WAIT: Duration = Duration::from_millis(5);

/// Event id with which a subscriber says it has taken the frames that arrived (publishers
/// notify frames with the default id 0; frames.md allows any).
pub const CONSUMED: usize = 201;

#[derive(Debug, thiserror::Error)]
#[error("iceoryx2 {what} for `{service}`: {detail}")]
pub struct TransportError {
    pub what: &'static str,
    pub service: String,
    pub detail: String,
}

/// `teachcell/<camera>/frames`.
pub fn service_name(camera: &str) -> String {
    format!("teachcell/{camera}/frames")
}

fn err<E: std::fmt::Debug>(what: &'static str, service: &str) -> impl FnOnce(E) -> TransportError {
    let service = service.to_string();
    move |e| TransportError {
        what,
        service,
        detail: format!("{e:?}"),
    }
}

/// iceoryx2 warns on stderr that it runs without a config file, which it is meant to here;
/// its own errors still show, and `IOX2_LOG_LEVEL` still sets its level.
fn quiet_iceoryx2() {
    set_log_level_from_env_or(LogLevel::Error);
}

fn node(service: &str) -> Result<Node<ipc::Service>, TransportError> {
    quiet_iceoryx2();
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(err("node creation", service))
}

/// Removes the stale resources of every dead iceoryx2 node (say, a camera process that was
/// killed), so that its service can be opened afresh. Returns how many were cleaned.
pub fn cleanup_dead_nodes() -> u64 {
    quiet_iceoryx2();
    let mut cleaned = 0;
    let _ = Node::<ipc::Service>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// A camera's two services, publish-subscribe for the frames and event for their
/// notifications, on a node of this process; both sides open them alike.
struct Services {
    name: String,
    node: Node<ipc::Service>,
    pubsub: PubSubFactory<ipc::Service, [u8], FrameHeader>,
    event: EventFactory<ipc::Service>,
}

impl Services {
    fn open(camera: &str) -> Result<Self, TransportError> {
        let name = service_name(camera);
        let node = node(&name)?;
        let sname = ServiceName::new(&name).map_err(err("service name", &name))?;
        let pubsub = node
            .service_builder(&sname)
            .publish_subscribe::<[u8]>()
            .user_header::<FrameHeader>()
            .open_or_create()
            .map_err(err("publish-subscribe service", &name))?;
        let event = node
            .service_builder(&sname)
            .event()
            .open_or_create()
            .map_err(err("event service", &name))?;
        Ok(Services {
            name,
            node,
            pubsub,
            event,
        })
    }
}

/// A camera's side of the contract.
pub struct FramePublisher {
    publisher: Publisher<ipc::Service, [u8], FrameHeader>,
    notifier: Notifier<ipc::Service>,
    consumed: Listener<ipc::Service>,
    max_len: usize,
    service: String,
    // Dropped last: the ports above belong to it.
    _node: Node<ipc::Service>,
}

impl FramePublisher {
    /// Opens (or creates) the camera's services; `max_len` is the largest payload it will
    /// ever send, fixed here (static allocation).
    pub fn open(camera: &str, max_len: usize) -> Result<Self, TransportError> {
        let svc = Services::open(camera)?;
        let name = &svc.name;
        let publisher = svc
            .pubsub
            .publisher_builder()
            .initial_max_slice_len(max_len)
            .allocation_strategy(AllocationStrategy::Static)
            .create()
            .map_err(err("publisher", name))?;
        let notifier = svc
            .event
            .notifier_builder()
            .create()
            .map_err(err("notifier", name))?;
        let consumed = svc
            .event
            .listener_builder()
            .create()
            .map_err(err("listener", name))?;
        Ok(FramePublisher {
            publisher,
            notifier,
            consumed,
            max_len,
            service: svc.name,
            _node: svc.node,
        })
    }

    /// Loans a payload of `len` bytes in shared memory, lets `fill` write it in place and
    /// return its header, sends it and notifies. The header is sent as returned (tests send
    /// broken ones on purpose).
    pub fn publish(
        &self,
        len: usize,
        fill: impl FnOnce(&mut [u8]) -> FrameHeader,
    ) -> Result<(), TransportError> {
        let name = || self.service.clone();
        if len > self.max_len {
            return Err(TransportError {
                what: "publish",
                service: name(),
                detail: format!(
                    "payload of {len} bytes exceeds the fixed maximum {}",
                    self.max_len
                ),
            });
        }
        let sample = self
            .publisher
            .loan_slice_uninit(len)
            .map_err(err("loan", &name()))?;
        let mut sample = sample.write_from_fn(|_| 0u8);
        let header = fill(sample.payload_mut());
        *sample.user_header_mut() = header;
        sample.send().map_err(err("send", &name()))?;
        self.notifier.notify().map_err(err("notify", &name()))?;
        Ok(())
    }
}

impl FramePublisher {
    /// Waits up to `timeout` (zero: only looks) for a subscriber to say it has taken the
    /// frames sent; true if one did.
    pub fn wait_consumed(&self, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        let mut seen = false;
        loop {
            let mark = |a: EventActivation| {
                seen |= a.id.as_value() == CONSUMED;
            };
            let left = deadline.saturating_duration_since(Instant::now());
            let r = if left.is_zero() {
                self.consumed.try_wait(mark)
            } else {
                self.consumed.timed_wait(mark, left)
            };
            if seen || r.is_err() || Instant::now() >= deadline {
                return seen;
            }
        }
    }
}

/// The daemon's (or a tool's) side of the contract.
pub struct FrameSubscriber {
    subscriber: Subscriber<ipc::Service, [u8], FrameHeader>,
    listener: Listener<ipc::Service>,
    consumed: Notifier<ipc::Service>,
    waitset: WaitSet<ipc::Service>,
    gate: FrameGate,
    service: String,
    last_frame: Instant,
    last_cleanup: Instant,
    node: Node<ipc::Service>,
}

impl FrameSubscriber {
    /// Opens (or creates) the camera's services; works whether or not a publisher exists yet.
    pub fn open(camera: &str) -> Result<Self, TransportError> {
        cleanup_dead_nodes();
        let svc = Services::open(camera)?;
        let name = &svc.name;
        let subscriber = svc
            .pubsub
            .subscriber_builder()
            .create()
            .map_err(err("subscriber", name))?;
        let listener = svc
            .event
            .listener_builder()
            .create()
            .map_err(err("listener", name))?;
        let consumed = svc
            .event
            .notifier_builder()
            .create()
            .map_err(err("notifier", name))?;
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(err("waitset", name))?;
        Ok(FrameSubscriber {
            subscriber,
            listener,
            consumed,
            waitset,
            gate: FrameGate::new(),
            service: svc.name,
            last_frame: Instant::now(),
            last_cleanup: Instant::now(),
            node: svc.node,
        })
    }

    pub fn counters(&self) -> FrameCounters {
        self.gate.counters
    }

    /// Waits up to `timeout` (at most 5 ms) for a notification, then hands every frame that
    /// has arrived and keeps the contract to `on_frame`, borrowed from shared memory. Returns
    /// how many frames were handed on.
    pub fn wait_and_drain(
        &mut self,
        timeout: Duration,
        mut on_frame: impl FnMut(&FrameView<'_>),
    ) -> Result<usize, TransportError> {
        let timeout = timeout.min(MAX_WAIT);
        {
            let guard = self
                .waitset
                .attach_notification(&self.listener)
                .map_err(err("waitset attach", &self.service))?;
            self.waitset
                .wait_and_process_once_with_timeout(
                    |id| {
                        if id.has_event_from(&guard) {
                            let _ = self.listener.try_wait(|_| {});
                        }
                        CallbackProgression::Continue
                    },
                    timeout,
                )
                .map_err(err("waitset wait", &self.service))?;
        }
        let mut handed = 0;
        loop {
            let sample = match self.subscriber.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => return Err(err("receive", &self.service)(e)),
            };
            if let Some(view) = self
                .gate
                .admit(sample.user_header(), sample.payload(), now_ns())
            {
                on_frame(&view);
                handed += 1;
            }
        }
        if handed > 0 {
            // Said after the frames were handled: a stepped camera renders the next now.
            let _ = self
                .consumed
                .notify_with_custom_event_id(EventId::new(CONSUMED));
            self.last_frame = Instant::now();
        } else if self.last_frame.elapsed() > Duration::from_secs(1)
            && self.last_cleanup.elapsed() > Duration::from_secs(1)
        {
            // A silent camera may have died: clear its stale resources so that it can come
            // back (its successor's frames then arrive through the same subscriber).
            self.node.try_cleanup_dead_nodes();
            self.last_cleanup = Instant::now();
        }
        Ok(handed)
    }
}
