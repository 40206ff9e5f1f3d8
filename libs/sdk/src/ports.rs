//! Ports of the graph: every service is created or opened here, from the pipeline's [`Qos`], so
//! all processes agree on it. An [`Outlet`] is a publisher with a notifier beside it; an
//! [`Inlet`] a subscriber with a listener, to attach to a WaitSet so that a reader sleeps until
//! data arrives. Generic over the service type: `ipc::Service` between processes,
//! `local::Service` inside one.

use crate::Qos;
use anyhow::{anyhow, Result};
use core::fmt::Debug;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use plumb_shm_types::FrameHeader;

/// A publisher and the notifier that wakes its readers.
pub struct Outlet<S: Service, T: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend = ()> {
    pub publisher: Publisher<S, T, H>,
    notifier: Notifier<S>,
    service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, T, H>,
    name: String,
    /// Lossless: after the first sample, readers get a moment to connect (see `notify`).
    lossless: bool,
    greeted: std::cell::Cell<bool>,
    /// Samples sent, for the node's status (`plumb status`).
    sent: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

/// How long a lossless publisher pauses after its first sample. iceoryx2 connects a subscriber
/// to a publisher on the subscriber's first receive after the publisher appeared; until then a
/// full queue is not waited on but dropped. The first sample wakes the readers, they receive and
/// are connected, and from then on backpressure holds.
const LOSSLESS_GREETING: core::time::Duration = core::time::Duration::from_millis(100);

impl<S: Service, T: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend> Outlet<S, T, H> {
    /// Wakes the readers after a `send`.
    pub fn notify(&self) -> Result<()> {
        self.notifier.notify().map_err(|e| anyhow!("{}: notify: {e:?}", self.name))?;
        self.sent.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        if self.lossless && !self.greeted.replace(true) {
            std::thread::sleep(LOSSLESS_GREETING);
        }
        Ok(())
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Subscribers connected to this service now.
    pub fn readers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Waits until at least `n` subscribers are connected (a finite source must not send into
    /// the void: with no history, a sample sent before its reader exists is lost). Fails after
    /// `timeout`, or returns `Ok(false)` on SIGINT/SIGTERM.
    pub fn wait_for_readers(&self, node: &Node<S>, n: usize, timeout: core::time::Duration) -> Result<bool> {
        let start = std::time::Instant::now();
        while self.readers() < n {
            if start.elapsed() > timeout {
                anyhow::bail!("{}: no reader connected within {timeout:?}", self.name);
            }
            if node.wait(core::time::Duration::from_millis(10)).is_err() {
                return Ok(false);
            }
        }
        Ok(true)
    }
}

impl<S: Service, T: Debug + ZeroCopySend + Copy + 'static> Outlet<S, T, ()> {
    /// Sends a copy of a small message and wakes the readers.
    pub fn send(&self, value: T) -> Result<()> {
        self.publisher.send_copy(value).map_err(|e| anyhow!("{}: send: {e:?}", self.name))?;
        self.notify()
    }
}

/// A subscriber and the listener that wakes its reader.
pub struct Inlet<S: Service, T: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend = ()> {
    pub subscriber: Subscriber<S, T, H>,
    pub listener: Listener<S>,
    name: String,
}

impl<S: Service, T: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend> Inlet<S, T, H> {
    /// Consumes the pending wake-ups; call on every wake-up, or the WaitSet fires again at once.
    pub fn drain_events(&self) {
        let _ = self.listener.try_wait(|_| {});
    }

    pub fn name(&self) -> &str {
        &self.name
    }
}

impl<S: Service, T: Debug + ZeroCopySend + Copy + 'static> Inlet<S, T, ()> {
    /// Drains the wake-ups, then hands every waiting message to `f`.
    pub fn for_each(&self, mut f: impl FnMut(T)) -> Result<()> {
        self.drain_events();
        while let Some(sample) = self.subscriber.receive().map_err(|e| anyhow!("{}: receive: {e:?}", self.name))? {
            f(*sample.payload());
        }
        Ok(())
    }
}

fn backpressure(qos: &Qos) -> BackpressureStrategy {
    if qos.lossless {
        BackpressureStrategy::RetryUntilDelivered
    } else {
        BackpressureStrategy::DiscardData
    }
}

fn service_name(name: &str) -> Result<ServiceName> {
    name.try_into().map_err(|e| anyhow!("service name {name:?}: {e:?}"))
}

fn event_service<S: Service>(
    node: &Node<S>,
    name: &str,
    qos: &Qos,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<S>> {
    node.service_builder(&service_name(name)?)
        .event()
        .max_notifiers(qos.max_publishers)
        .max_listeners(qos.messages_max_subscribers.max(qos.frames_max_subscribers))
        .max_nodes(qos.max_nodes)
        .open_or_create()
        .map_err(|e| anyhow!("event service {name}: {e:?}"))
}

fn message_service<S: Service, T: Debug + ZeroCopySend + 'static>(
    node: &Node<S>,
    name: &str,
    qos: &Qos,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, T, ()>> {
    // The measurements keep a history of one reader's buffer: a sink started again (publish after
    // a crash) is handed what was sent while it was down, and skips by `seq` what it had
    // written. The other services keep none: a fusion started again must not pair stale axes.
    let history = if name == plumb_shm_types::names::MEASUREMENT { qos.messages_buffer } else { 0 };
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<T>()
        .subscriber_max_buffer_size(qos.messages_buffer)
        .subscriber_max_borrowed_samples(2)
        .max_subscribers(qos.messages_max_subscribers)
        .max_publishers(qos.max_publishers)
        .max_nodes(qos.max_nodes)
        .history_size(history)
        .enable_safe_overflow(!qos.lossless)
        .open_or_create()
        .map_err(|e| anyhow!("service {name}: {e:?}"))
}

fn frames_service<S: Service>(
    node: &Node<S>,
    name: &str,
    qos: &Qos,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, [u8], FrameHeader>> {
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<[u8]>()
        .user_header::<FrameHeader>()
        .subscriber_max_buffer_size(qos.frames_buffer)
        // Two: a reader skipping to the newest frame holds one while it takes the next.
        .subscriber_max_borrowed_samples(2)
        .max_subscribers(qos.frames_max_subscribers)
        .max_publishers(1)
        .max_nodes(qos.max_nodes)
        .history_size(0)
        .enable_safe_overflow(!qos.lossless)
        .open_or_create()
        .map_err(|e| anyhow!("frame service {name}: {e:?}"))
}

impl<S: Service, T: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend> Outlet<S, T, H> {
    /// The outlet of a publisher: the notifier beside it on the event service of the same name.
    fn new(
        node: &Node<S>,
        service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, T, H>,
        publisher: Publisher<S, T, H>,
        name: &str,
        qos: &Qos,
    ) -> Result<Self> {
        let notifier = event_service(node, name, qos)?
            .notifier_builder()
            .create()
            .map_err(|e| anyhow!("notifier on {name}: {e:?}"))?;
        Ok(Self {
            publisher,
            notifier,
            service,
            name: name.into(),
            lossless: qos.lossless,
            greeted: std::cell::Cell::new(false),
            sent: counter(name),
        })
    }
}

/// The listener that wakes a reader of `name`.
fn listener<S: Service>(node: &Node<S>, name: &str, qos: &Qos) -> Result<Listener<S>> {
    event_service(node, name, qos)?.listener_builder().create().map_err(|e| anyhow!("listener on {name}: {e:?}"))
}

/// A publisher of small messages on `name`.
pub fn message_outlet<S: Service, T: Debug + ZeroCopySend + 'static>(
    node: &Node<S>,
    name: &str,
    qos: &Qos,
) -> Result<Outlet<S, T>> {
    let service = message_service::<S, T>(node, name, qos)?;
    let publisher = service
        .publisher_builder()
        .max_loaned_samples(2)
        .backpressure_strategy(backpressure(qos))
        .create()
        .map_err(|e| anyhow!("publisher on {name}: {e:?}"))?;
    Outlet::new(node, service, publisher, name, qos)
}

/// A subscriber of small messages on `name`.
pub fn message_inlet<S: Service, T: Debug + ZeroCopySend + 'static>(
    node: &Node<S>,
    name: &str,
    qos: &Qos,
) -> Result<Inlet<S, T>> {
    let service = message_service::<S, T>(node, name, qos)?;
    let subscriber = service.subscriber_builder().create().map_err(|e| anyhow!("subscriber on {name}: {e:?}"))?;
    Ok(Inlet { subscriber, listener: listener(node, name, qos)?, name: name.into() })
}

/// The frame publisher of a camera, sized for frames of `max_bytes`: the camera loans a slice,
/// writes the image in place and sends it.
pub fn frames_outlet<S: Service>(
    node: &Node<S>,
    name: &str,
    qos: &Qos,
    max_bytes: usize,
) -> Result<Outlet<S, [u8], FrameHeader>> {
    let service = frames_service(node, name, qos)?;
    let publisher = service
        .publisher_builder()
        .initial_max_slice_len(max_bytes)
        .allocation_strategy(AllocationStrategy::Static)
        .max_loaned_samples(1)
        .backpressure_strategy(backpressure(qos))
        .create()
        .map_err(|e| anyhow!("frame publisher on {name}: {e:?}"))?;
    Outlet::new(node, service, publisher, name, qos)
}

/// The frame subscriber of an extractor: it reads each frame in place.
pub fn frames_inlet<S: Service>(node: &Node<S>, name: &str, qos: &Qos) -> Result<Inlet<S, [u8], FrameHeader>> {
    let service = frames_service(node, name, qos)?;
    let subscriber = service.subscriber_builder().create().map_err(|e| anyhow!("frame subscriber on {name}: {e:?}"))?;
    Ok(Inlet { subscriber, listener: listener(node, name, qos)?, name: name.into() })
}

/// The send counters of this process's outlets, by service name (the node's status shows them).
static COUNTERS: std::sync::Mutex<Vec<(String, std::sync::Arc<std::sync::atomic::AtomicU64>)>> =
    std::sync::Mutex::new(Vec::new());

/// The counter an outlet of `service` bumps on every send; a node that sends outside iceoryx2
/// (an output's sentences, a server's replies) counts them on one of its own, under a name
/// that says where they go, and `plumb status` shows it with the outlets.
pub fn counter(service: &str) -> std::sync::Arc<std::sync::atomic::AtomicU64> {
    let c = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    if let Ok(mut all) = COUNTERS.lock() {
        all.push((service.to_string(), c.clone()));
    }
    c
}

/// Samples sent so far by each outlet of this process.
pub fn sent_counts() -> Vec<(String, u64)> {
    COUNTERS
        .lock()
        .map(|c| c.iter().map(|(n, v)| (n.clone(), v.load(std::sync::atomic::Ordering::Relaxed))).collect())
        .unwrap_or_default()
}
