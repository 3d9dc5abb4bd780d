//! `formation-gs mocap listen` (connect to Motive and print what it sends, optionally
//! recording it to MCAP) and `formation-gs natnet-serve` (a stand-in Motive streaming a
//! recording or simulated poses as NatNet over UDP).

use std::net::Ipv4Addr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context as _, bail};
use mocap::axes::{self, UpAxis};
use mocap::client::{ClientConfig, ClientStatus, NatNetClient, ServerSummary, Transport};
use mocap::frame::{BodyRef, MocapFrame, PoseTable};
use mocap::natnet::{self, Version};
use mocap::record::{MocapRecorder, RecordingInfo};
use mocap::replay::{ReplaySource, ReplaySpeed};
use mocap::server::{NatNetServer, ServerConfig, ServerTransport};
use mocap::source::{Clock, PoseSource, SimulatedSource, SystemClock};

/// Arguments of `mocap`.
#[derive(Debug, clap::Args)]
pub struct MocapArgs {
    #[command(subcommand)]
    pub command: MocapCommand,
}

#[derive(Debug, clap::Subcommand)]
pub enum MocapCommand {
    /// Connect to a NatNet server (Motive) and print the server, its rigid bodies, the frame
    /// rate, losses and latency; with --record, write the session to an MCAP file.
    Listen(ListenArgs),
}

/// Arguments of `mocap listen`.
#[derive(Debug, clap::Args)]
pub struct ListenArgs {
    /// Address of the machine running Motive.
    #[arg(long, default_value = "127.0.0.1", value_name = "IPV4")]
    pub server: Ipv4Addr,
    /// Motive's command port.
    #[arg(long, default_value_t = natnet::COMMAND_PORT)]
    pub command_port: u16,
    /// Data port for multicast frames [default: what the server announces, else 1511].
    #[arg(long)]
    pub data_port: Option<u16>,
    /// Receive frames by unicast instead of multicast.
    #[arg(long)]
    pub unicast: bool,
    /// Multicast group.
    #[arg(long, default_value_t = natnet::MULTICAST_GROUP, value_name = "IPV4")]
    pub multicast_group: Ipv4Addr,
    /// Address of the local interface to join the group on [default: the one that routes to
    /// the server].
    #[arg(long, value_name = "IPV4")]
    pub interface: Option<Ipv4Addr>,
    /// Local address of the command socket.
    #[arg(long, default_value = "0.0.0.0", value_name = "IPV4")]
    pub local: Ipv4Addr,
    /// Ask for this bitstream version, e.g. 3.1 (unicast only).
    #[arg(long, value_name = "MAJOR.MINOR", value_parser = parse_version)]
    pub bitstream: Option<Version>,
    /// Up axis Motive streams (y: Motive's default; z: passed through).
    #[arg(long, default_value = "y", value_parser = parse_up_axis)]
    pub up_axis: UpAxis,
    /// Check the up axis: this rigid body (name or id:N) rests or hovers at this height in
    /// metres, within 0.15 m, e.g. `--check-height cf1=0.0`. Repeatable.
    #[arg(long, value_name = "BODY=METRES", value_parser = parse_height_check)]
    pub check_height: Vec<(BodyRef, f64)>,
    /// Record the session to this MCAP file.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Stop after this many seconds.
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Stop after this many frames.
    #[arg(long)]
    pub frames: Option<u64>,
    /// How long to wait for the server to answer.
    #[arg(long, default_value_t = 5.0, value_name = "SECONDS")]
    pub connect_timeout: f64,
    /// Print a status line this often.
    #[arg(long, default_value_t = 1.0, value_name = "SECONDS")]
    pub interval: f64,
}

/// Arguments of `natnet-serve`.
#[derive(Debug, clap::Args)]
pub struct NatnetServeArgs {
    /// Stream this mocap recording (MCAP) instead of simulated poses.
    #[arg(long, value_name = "FILE.mcap")]
    pub replay: Option<PathBuf>,
    /// Replay speed: 1 (original timing), a factor like 2 or 0.5, or `max`.
    #[arg(long, default_value = "1", value_parser = parse_speed)]
    pub speed: ReplaySpeed,
    /// Simulate this many rigid bodies (cf1, cf2, …) hovering on a circle at 1 m.
    #[arg(long, default_value_t = 3, conflicts_with = "replay")]
    pub simulate: usize,
    /// Simulated frame rate.
    #[arg(
        long,
        default_value_t = 100.0,
        value_name = "HZ",
        conflicts_with = "replay"
    )]
    pub rate: f64,
    /// Make this simulated body id lose tracking 0.3 s of every second. Repeatable.
    #[arg(long, value_name = "ID", conflicts_with = "replay")]
    pub occlude: Vec<i32>,
    /// Do not send every N-th frame (simulated network loss).
    #[arg(long, value_name = "N")]
    pub drop_every: Option<u32>,
    /// Start streaming only when the first client says CONNECT.
    #[arg(long)]
    pub wait_for_client: bool,
    /// Address to bind the command socket to.
    #[arg(long, default_value = "127.0.0.1", value_name = "IPV4")]
    pub bind: Ipv4Addr,
    #[arg(long, default_value_t = natnet::COMMAND_PORT)]
    pub command_port: u16,
    #[arg(long, default_value_t = natnet::DATA_PORT)]
    pub data_port: u16,
    /// Stream by unicast to connected clients instead of multicast.
    #[arg(long)]
    pub unicast: bool,
    #[arg(long, default_value_t = natnet::MULTICAST_GROUP, value_name = "IPV4")]
    pub multicast_group: Ipv4Addr,
    /// Interface address to send multicast out of.
    #[arg(long, default_value = "127.0.0.1", value_name = "IPV4")]
    pub multicast_interface: Ipv4Addr,
    /// NatNet bitstream version to stream.
    #[arg(long, default_value = "4.1", value_name = "MAJOR.MINOR", value_parser = parse_version)]
    pub natnet_version: Version,
    /// Up axis of the streamed coordinates (y, like Motive's default, or z).
    #[arg(long, default_value = "y", value_parser = parse_up_axis)]
    pub up_axis: UpAxis,
    /// Stop after this many seconds.
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Print a status line this often.
    #[arg(long, default_value_t = 1.0, value_name = "SECONDS")]
    pub interval: f64,
}

fn parse_version(s: &str) -> Result<Version, String> {
    let v: Version = s
        .parse()
        .map_err(|e: natnet::VersionParseError| e.to_string())?;
    if !v.is_supported() {
        return Err(format!("NatNet {v} is not supported (2.5 … 4.x)"));
    }
    Ok(v)
}

fn parse_up_axis(s: &str) -> Result<UpAxis, String> {
    s.parse().map_err(|e: axes::UpAxisError| e.to_string())
}

fn parse_speed(s: &str) -> Result<ReplaySpeed, String> {
    s.parse()
        .map_err(|e: mocap::replay::ReplayError| e.to_string())
}

fn parse_height_check(s: &str) -> Result<(BodyRef, f64), String> {
    let (body, height) = s
        .rsplit_once('=')
        .ok_or_else(|| format!("`{s}`: expected BODY=METRES, e.g. cf1=0.0"))?;
    let body: BodyRef = body
        .parse()
        .map_err(|e: mocap::frame::BodyRefError| e.to_string())?;
    let height: f64 = height
        .trim()
        .parse()
        .map_err(|_| format!("`{s}`: height `{height}` is not a number of metres"))?;
    Ok((body, height))
}

fn seconds(value: f64, what: &str) -> anyhow::Result<Duration> {
    Duration::try_from_secs_f64(value)
        .ok()
        .filter(|d| !d.is_zero())
        .with_context(|| format!("{what} must be a positive number of seconds, not {value}"))
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")
}

pub fn run_mocap(args: MocapArgs) -> anyhow::Result<ExitCode> {
    match args.command {
        MocapCommand::Listen(listen) => runtime()?.block_on(run_listen(listen)),
    }
}

pub fn run_natnet_serve(args: NatnetServeArgs) -> anyhow::Result<ExitCode> {
    runtime()?.block_on(serve(args))
}

fn ms(seconds: f64) -> String {
    format!("{:.2} ms", seconds * 1e3)
}

async fn run_listen(args: ListenArgs) -> anyhow::Result<ExitCode> {
    let interval = seconds(args.interval, "--interval")?;
    let connect_timeout = seconds(args.connect_timeout, "--connect-timeout")?;
    let stop_after = args
        .duration
        .map(|d| seconds(d, "--duration"))
        .transpose()?;
    if args.bitstream.is_some() && !args.unicast {
        eprintln!(
            "note: --bitstream only takes effect with --unicast; NatNet multicast has one version"
        );
    }
    let clock: Arc<dyn Clock> = SystemClock::shared();
    let mut client = NatNetClient::start(client_config(&args), clock.clone()).await?;
    let server = client.wait_connected(connect_timeout).await?;
    print_connection(&args, &client, &server);
    let mut recorder = match &args.record {
        Some(path) => Some(open_recorder(path, &args, &client, &server)?),
        None => None,
    };
    let listened = listen(
        &args,
        &mut client,
        &server,
        clock.as_ref(),
        (interval, stop_after),
        recorder.as_mut(),
    )
    .await?;
    print_summary(&client.status(), &listened);
    if let (Some(rec), Some(path)) = (recorder, &args.record) {
        let frames = rec.frames();
        rec.finish()
            .with_context(|| format!("finishing the recording {}", path.display()))?;
        println!("recorded {frames} frames to {}", path.display());
    }
    for (body, _) in &listened.checks {
        println!("up-axis check: {body} was never tracked");
    }
    if listened.total == 0 && listened.end_reason != "interrupted" {
        let mode = match client.status().transport {
            Some(Transport::Multicast { group, .. }) => format!("multicast to {group}"),
            Some(Transport::Unicast) => "unicast".to_owned(),
            None => "an unknown mode".to_owned(),
        };
        eprintln!("no frame received: the server streams {mode}");
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}

/// The client's settings from the command line.
fn client_config(args: &ListenArgs) -> ClientConfig {
    let transport = if args.unicast {
        Transport::Unicast
    } else {
        Transport::Multicast {
            group: args.multicast_group,
            interface: args.interface,
        }
    };
    ClientConfig {
        command_port: args.command_port,
        data_port: args.data_port,
        local_address: args.local,
        transport,
        bitstream: args.bitstream,
        up_axis: args.up_axis,
        ..ClientConfig::new(args.server)
    }
}

/// What the server said it is, and how its frames reach this client.
fn print_connection(args: &ListenArgs, client: &NatNetClient, server: &ServerSummary) {
    println!(
        "server: {} {} at {}, NatNet {}{}",
        server.application,
        server.app_version,
        client.server(),
        server.natnet_version,
        server
            .clock_frequency
            .map(|f| format!(", clock {f} Hz"))
            .unwrap_or_default()
    );
    match client.transport() {
        Transport::Multicast { group, interface } => {
            let port = args
                .data_port
                .or(server.data_port)
                .unwrap_or(natnet::DATA_PORT);
            let iface = interface.unwrap_or(Ipv4Addr::UNSPECIFIED);
            println!("frames: multicast {group}:{port}, joined on interface {iface}");
        }
        Transport::Unicast => println!("frames: unicast to this client"),
    }
    if let Some(note) = client.status().mode_note {
        println!("mode: {note}");
    }
    println!(
        "up axis: taking the server to stream {} (--up-axis), shown Z-up (SI, metres)",
        args.up_axis
    );
}

/// An MCAP recorder at `path` whose metadata names the server and the session.
fn open_recorder(
    path: &std::path::Path,
    args: &ListenArgs,
    client: &NatNetClient,
    server: &ServerSummary,
) -> anyhow::Result<FileRecorder> {
    let info = RecordingInfo::default()
        .with("source", "natnet")
        .with(
            "server",
            format!("{} {}", server.application, server.app_version),
        )
        .with("server_address", client.server().to_string())
        .with("natnet_version", server.natnet_version.to_string())
        .with("up_axis_streamed", args.up_axis.name())
        .with(
            "recorded_by",
            concat!("formation-gs ", env!("CARGO_PKG_VERSION")),
        );
    let recorder = MocapRecorder::create(path, &info)
        .with_context(|| format!("cannot record to {}", path.display()))?;
    println!("recording to {}", path.display());
    Ok(recorder)
}

/// A recording written to a file.
type FileRecorder = MocapRecorder<std::io::BufWriter<std::fs::File>>;

/// How a listening session ended.
struct Listened {
    end_reason: &'static str,
    /// Frames received.
    total: u64,
    /// The height checks whose body was never tracked.
    checks: Vec<(BodyRef, f64)>,
}

/// Receives frames (recording each, running the height checks) and prints the status every
/// `interval`, until the stream ends, the frame count or `stop_after` is reached, or Ctrl-C.
async fn listen(
    args: &ListenArgs,
    client: &mut NatNetClient,
    server: &ServerSummary,
    clock: &dyn Clock,
    (interval, stop_after): (Duration, Option<Duration>),
    mut recorder: Option<&mut FileRecorder>,
) -> anyhow::Result<Listened> {
    let started = clock.now();
    let mut table = PoseTable::new();
    let mut printed_bodies = 0usize;
    let mut printed_version = Some(server.natnet_version);
    let mut window_start = started;
    let mut window_frames = 0u64;
    let mut total = 0u64;
    let mut checks = args.check_height.clone();
    let mut ticker = tokio::time::interval(interval);
    ticker.tick().await;
    let ctrl_c = tokio::signal::ctrl_c();
    tokio::pin!(ctrl_c);
    let mut end_reason = "stopped";
    loop {
        tokio::select! {
            frame = client.next_frame() => {
                let Some(frame) = frame? else { break };
                let now = clock.now();
                table.update(&frame, now);
                if let Some(rec) = recorder.as_deref_mut() {
                    rec.write_frame(&frame).context("writing the recording")?;
                }
                check_heights(&mut checks, &frame, args.up_axis);
                total += 1;
                window_frames += 1;
                if args.frames.is_some_and(|n| total >= n) {
                    end_reason = "frame count reached";
                    break;
                }
            }
            _ = ticker.tick() => {
                let status = client.status();
                if status.bodies.len() != printed_bodies {
                    printed_bodies = status.bodies.len();
                    let names: Vec<String> = status.bodies.iter().map(|b| format!("{} (id {})", b.name, b.id)).collect();
                    println!("rigid bodies ({}): {}", names.len(), names.join(", "));
                }
                if status.version != printed_version {
                    printed_version = status.version;
                    if let Some(v) = status.version.filter(|&v| v != server.natnet_version) {
                        println!("bitstream: decoding NatNet {v}, as asked for");
                    }
                }
                let now = clock.now();
                let rate = window_frames as f64 / (now - window_start).as_secs_f64().max(1e-9);
                print_status(now, started, rate, &status, &table);
                window_start = now;
                window_frames = 0;
                if stop_after.is_some_and(|d| now - started >= d) {
                    end_reason = "duration reached";
                    break;
                }
            }
            _ = &mut ctrl_c => {
                end_reason = "interrupted";
                break;
            }
        }
    }
    Ok(Listened {
        end_reason,
        total,
        checks,
    })
}

/// The session's counts: frames, losses, decode errors, and why latency is unknown.
fn print_summary(status: &ClientStatus, listened: &Listened) {
    let s = &status.stats;
    println!(
        "{}: {} frames, {} missed in {} gaps, {} duplicates, {} late, {} restarts, \
         {} undecodable packets, {} silent stream losses, {} undecodable streams",
        listened.end_reason,
        s.frames,
        s.missed_frames,
        s.gaps,
        s.duplicates,
        s.late,
        s.counter_resets,
        s.decode_errors,
        s.stream_losses,
        s.undecodable_streams
    );
    if let Some(err) = &status.first_decode_error {
        println!("first decode error: {err}");
    }
    if let Some(why) = &status.latency_unknown {
        println!("latency unknown: {why}");
    }
}

/// Runs each pending height check on its body's first valid pose, then drops it.
fn check_heights(checks: &mut Vec<(BodyRef, f64)>, frame: &MocapFrame, axis: UpAxis) {
    checks.retain(|(body, height)| {
        let Some(pose) = frame.valid_bodies().find(|b| body.matches(b)) else {
            return true;
        };
        match axes::check_height(pose, axis, *height, 0.15) {
            Ok(()) => println!(
                "up-axis check: {body} at z = {:.3} m, as expected",
                pose.position.z
            ),
            Err(e) => println!("up-axis check FAILED: {e}"),
        }
        false
    });
}

/// A pose older than this is shown as stale, not tracked.
const STALE: Duration = Duration::from_millis(500);

fn print_status(
    now: Duration,
    started: Duration,
    rate: f64,
    status: &ClientStatus,
    table: &PoseTable,
) {
    let s = &status.stats;
    let latency = match (status.latency, &status.latency_unknown) {
        (Some(l), _) => ms(l),
        (None, Some(_)) => "unknown".to_owned(),
        (None, None) => "-".to_owned(),
    };
    let rtt = status
        .round_trip
        .map_or("-".to_owned(), |d| ms(d.as_secs_f64()));
    let tracked = table.iter().filter(|p| p.age(now) <= STALE).count();
    let known = status.bodies.len().max(table.iter().count());
    let silence = match table.last_frame() {
        Some((_, at)) if now.saturating_sub(at) > STALE => {
            format!("  (no frames for {:.1} s)", (now - at).as_secs_f64())
        }
        None => "  (no frames yet)".to_owned(),
        _ => String::new(),
    };
    println!(
        "t {:>6.1} s  {rate:>7.1} Hz  frame {}  missed {}  dup {}  latency {latency}  rtt {rtt}  tracked {tracked}/{known}{silence}",
        (now - started).as_secs_f64(),
        status
            .last_frame_number
            .map_or("-".to_owned(), |n| n.to_string()),
        s.missed_frames,
        s.duplicates,
    );
    for pose in table.iter().filter(|p| p.age(now) <= STALE) {
        let p = pose.pose.position;
        let name = pose
            .pose
            .name
            .as_deref()
            .map_or(format!("id {}", pose.pose.id), str::to_owned);
        println!(
            "    {name:<12} x {:+8.3}  y {:+8.3}  z {:+8.3} m",
            p.x, p.y, p.z
        );
    }
}

async fn serve(args: NatnetServeArgs) -> anyhow::Result<ExitCode> {
    let interval = seconds(args.interval, "--interval")?;
    let stop_after = args
        .duration
        .map(|d| seconds(d, "--duration"))
        .transpose()?;
    let clock = SystemClock::shared();
    let source: Box<dyn PoseSource> = match &args.replay {
        Some(path) => Box::new(
            ReplaySource::open(path, args.speed, clock.clone())
                .with_context(|| format!("cannot replay {}", path.display()))?,
        ),
        None => {
            if args.simulate == 0 {
                bail!("--simulate needs at least one body");
            }
            if !(args.rate.is_finite() && (1.0..=10_000.0).contains(&args.rate)) {
                bail!("--rate must be between 1 and 10000 Hz, not {}", args.rate);
            }
            let mut sim = SimulatedSource::hover_circle(args.simulate, args.rate, clock.clone());
            for &id in &args.occlude {
                sim = sim.with_occlusion(id, 1.0, 0.3);
            }
            Box::new(sim)
        }
    };
    let description = source.describe();
    let transport = if args.unicast {
        ServerTransport::Unicast
    } else {
        ServerTransport::Multicast {
            group: args.multicast_group,
            interface: args.multicast_interface,
        }
    };
    let config = ServerConfig {
        bind: args.bind,
        command_port: args.command_port,
        data_port: args.data_port,
        transport,
        version: args.natnet_version,
        up_axis: args.up_axis,
        drop_every: args.drop_every,
        wait_for_client: args.wait_for_client,
        ..ServerConfig::default()
    };
    let server = NatNetServer::start(config, source).await?;
    let how = match transport {
        ServerTransport::Multicast { group, interface } => {
            format!("multicast to {group}:{} out of {interface}", args.data_port)
        }
        ServerTransport::Unicast => "unicast to connected clients".to_owned(),
    };
    println!(
        "NatNet {} server at {} ({how}), streaming {} axes: {description}",
        args.natnet_version,
        server.command_addr(),
        args.up_axis
    );
    let stats_rx = server.stats_receiver();
    let started = clock.now();
    let mut ticker = tokio::time::interval(interval);
    ticker.tick().await;
    let ctrl_c = tokio::signal::ctrl_c();
    tokio::pin!(ctrl_c);
    let waiting = server.wait();
    tokio::pin!(waiting);
    let mut last = (started, 0u64);
    let stats = loop {
        tokio::select! {
            done = &mut waiting => break done?,
            _ = ticker.tick() => {}
            _ = &mut ctrl_c => {
                println!("interrupted");
                return Ok(ExitCode::SUCCESS);
            }
        }
        let now = clock.now();
        let stats = stats_rx.borrow().clone();
        let rate = (stats.frames_sent - last.1) as f64 / (now - last.0).as_secs_f64().max(1e-9);
        last = (now, stats.frames_sent);
        println!(
            "t {:>6.1} s  sent {} frames ({rate:.1} Hz), withheld {}, unicast clients {}, CONNECTs {}",
            (now - started).as_secs_f64(),
            stats.frames_sent,
            stats.frames_dropped,
            stats.clients,
            stats.connects
        );
        if stop_after.is_some_and(|d| now - started >= d) {
            println!("duration reached");
            return Ok(ExitCode::SUCCESS);
        }
    };
    println!(
        "source ended: {} frames sent, {} withheld, {} CONNECTs answered",
        stats.frames_sent, stats.frames_dropped, stats.connects
    );
    Ok(ExitCode::SUCCESS)
}
