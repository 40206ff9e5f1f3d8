//! Modbus TCP output node (`kind = "modbus"`): the latest measurement as input registers
//! (`registers.rs`, docs/OUTPUTS.md), served by `tokio-modbus` to the PLCs that ask, with a
//! heartbeat register that counts up every second.

pub mod registers;

use anyhow::{anyhow, Context, Result};
use plumb_runtime::contract::{NodeContext, NodeContract, Ports};
use plumb_runtime::{NodeSpec, PipelineConfig};
use registers::COUNT;
use serde::Deserialize;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use tokio_modbus::prelude::{ExceptionCode, Request, Response};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    /// The address the server listens on.
    #[serde(default = "default_listen")]
    listen: String,
    /// With no measurement for this long, the registers say so (NaN, status 0xFFFF) rather
    /// than go on showing the last one.
    #[serde(default = "default_stale")]
    stale_after_s: f64,
}

fn default_listen() -> String {
    "127.0.0.1:5020".into()
}

fn default_stale() -> f64 {
    2.0
}

impl Params {
    fn check(&self) -> Result<SocketAddr, String> {
        if !(self.stale_after_s.is_finite() && self.stale_after_s > 0.0) {
            return Err(format!("stale_after_s must be > 0, got {}", self.stale_after_s));
        }
        self.listen
            .parse()
            .map_err(|_| format!("listen = {:?}: expected an address HOST:PORT, e.g. \"127.0.0.1:5020\"", self.listen))
    }
}

/// `kind = "modbus"`.
#[derive(Debug)]
pub struct Modbus;

impl NodeContract for Modbus {
    fn kind(&self) -> &'static str {
        "modbus"
    }

    fn check(&self, _cfg: &PipelineConfig, spec: &NodeSpec) -> Result<Ports, String> {
        let params: Params = spec.params()?;
        params.check()?;
        Ok(Ports::measurement_sink())
    }

    fn run(&self, ctx: NodeContext<'_>) -> Result<()> {
        let p: Params = ctx.spec.params().map_err(|e| anyhow!(e))?;
        let addr = p.check().map_err(|e| anyhow!(e))?;
        let node = ctx.spec.name.clone();
        let map = Arc::new(Mutex::new({
            let mut regs = [0u16; COUNT];
            registers::clear(&mut regs);
            regs
        }));
        // Bound here, so that an address in use fails the node with one line, before any wait.
        let listener = std::net::TcpListener::bind(addr).with_context(|| format!("modbus: listening on {addr}"))?;
        listener.set_nonblocking(true)?;
        let replies = plumb_runtime::ports::counter(&format!("modbus tcp://{addr} replies"));
        let server = Server::start(listener, map.clone(), replies, &node)?;
        tracing::info!(node = %node, "serving input registers 0–{} on {addr}", COUNT - 1);
        let stale_ns = (p.stale_after_s * 1e9) as i64;
        // When the last measurement came (monotonic ns); read by the tick, set by each measurement.
        let last = std::cell::Cell::new(None::<i64>);
        let result = plumb_runtime::feed::serve_measurements(
            ctx.cfg,
            &plumb_runtime::ports::create_node::<iceoryx2::prelude::ipc::Service>(ctx.cfg, &node)?,
            &[],
            Some(core::time::Duration::from_millis(250)),
            |m| {
                if let Ok(mut regs) = map.lock() {
                    registers::write(&mut regs, m);
                }
                last.set(Some(plumb_runtime::clock::mono_ns()));
                Ok(())
            },
            || {
                if let Some(why) = server.stopped() {
                    anyhow::bail!("modbus on {addr}: {why}");
                }
                if last.get().is_some_and(|t| plumb_runtime::clock::mono_ns() - t > stale_ns) {
                    if let Ok(mut regs) = map.lock() {
                        registers::clear(&mut regs);
                    }
                    tracing::warn!(node = %node, "no measurement for {} s: the registers say none (status 0xFFFF)", p.stale_after_s);
                    last.set(None);
                }
                Ok(())
            },
        );
        server.stop();
        result
    }
}

/// The register map, read-only, for function 04 (input registers) and, for PLCs that only read
/// holding registers, 03 with the same map.
#[derive(Clone)]
struct Service {
    map: Arc<Mutex<[u16; COUNT]>>,
    replies: Arc<AtomicU64>,
}

impl tokio_modbus::server::Service for Service {
    type Request = Request<'static>;
    type Response = Response;
    type Exception = ExceptionCode;
    type Future = std::future::Ready<Result<Response, ExceptionCode>>;

    fn call(&self, req: Request<'static>) -> Self::Future {
        let read = |addr: u16, count: u16| -> Result<Vec<u16>, ExceptionCode> {
            let (start, end) = (usize::from(addr), usize::from(addr) + usize::from(count));
            if count == 0 || end > COUNT {
                return Err(ExceptionCode::IllegalDataAddress);
            }
            let regs = self.map.lock().map_err(|_| ExceptionCode::ServerDeviceFailure)?;
            Ok(regs[start..end].to_vec())
        };
        let reply = match req {
            Request::ReadInputRegisters(addr, count) => read(addr, count).map(Response::ReadInputRegisters),
            Request::ReadHoldingRegisters(addr, count) => read(addr, count).map(Response::ReadHoldingRegisters),
            _ => Err(ExceptionCode::IllegalFunction),
        };
        if reply.is_ok() {
            self.replies.fetch_add(1, Ordering::Relaxed);
        }
        std::future::ready(reply)
    }
}

/// The server's runtime: one tokio thread, serving every client and counting the heartbeat.
struct Server {
    runtime: tokio::runtime::Runtime,
    /// Why the server stopped accepting, if it did: the node then fails, and its `restart`
    /// policy starts it again, rather than go on holding a socket that answers no one.
    stopped: Arc<Mutex<Option<String>>>,
}

impl Server {
    fn start(
        listener: std::net::TcpListener,
        map: Arc<Mutex<[u16; COUNT]>>,
        replies: Arc<AtomicU64>,
        node: &str,
    ) -> Result<Self> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name(format!("{node}-modbus"))
            .enable_all()
            .build()
            .context("modbus: starting its runtime")?;
        let beat = map.clone();
        runtime.spawn(async move {
            let mut every = tokio::time::interval(std::time::Duration::from_secs(1));
            loop {
                every.tick().await;
                if let Ok(mut regs) = beat.lock() {
                    regs[registers::HEARTBEAT] = regs[registers::HEARTBEAT].wrapping_add(1);
                }
            }
        });
        let stopped = Arc::new(Mutex::new(None));
        let stopped_by = stopped.clone();
        let quiet = node.to_string();
        let listener = {
            let _guard = runtime.enter();
            tokio::net::TcpListener::from_std(listener).context("modbus: handing the socket to its runtime")?
        };
        runtime.spawn(async move {
            let service = Service { map, replies };
            let server = tokio_modbus::server::tcp::Server::new(listener);
            let new_service =
                move |_peer: SocketAddr| -> std::io::Result<Option<Service>> { Ok(Some(service.clone())) };
            let on_connected = |stream, peer| {
                let new_service = new_service.clone();
                async move { tokio_modbus::server::tcp::accept_tcp_connection(stream, peer, new_service) }
            };
            let on_error = move |e: std::io::Error| tracing::debug!(node = %quiet, "modbus client: {e}");
            let why = match server.serve(&on_connected, on_error).await {
                Err(e) => format!("the server stopped accepting clients: {e}"),
                Ok(()) => "the server stopped accepting clients".to_string(),
            };
            if let Ok(mut s) = stopped_by.lock() {
                *s = Some(why);
            }
        });
        Ok(Self { runtime, stopped })
    }

    /// Why the server stopped, if it has.
    fn stopped(&self) -> Option<String> {
        self.stopped.lock().ok().and_then(|s| s.clone())
    }

    fn stop(self) {
        self.runtime.shutdown_timeout(std::time::Duration::from_secs(1));
    }
}
