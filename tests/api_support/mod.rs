//! A daemon on a loopback port for the API and page tests, and the client calls they share.
#![allow(dead_code)]

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use formation_gs::api::station::{LabEnvMaker, StationOptions};
use formation_gs::api::{Daemon, ServeConfig};
use formation_gs::flight::LabConfig;
use serde_json::{Value, json};
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

pub const TOKEN: &str = "test-token-0123456789";

/// A daemon serving on 127.0.0.1 with a random port, stopped (as by SIGTERM) on `stop`.
pub struct TestDaemon {
    pub addr: SocketAddr,
    pub recordings: PathBuf,
    pub client: reqwest::Client,
    stop: Option<oneshot::Sender<()>>,
    task: Option<JoinHandle<std::io::Result<()>>>,
}

/// A fresh folder under the test target's scratch space.
pub fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!(
        "{name}-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0)
    ));
    std::fs::create_dir_all(&dir).expect("scratch folder");
    dir
}

impl TestDaemon {
    /// The simulated lab with `config`, flights at `speed` × real time.
    pub async fn start(config: LabConfig, speed: f64, name: &str) -> Self {
        Self::start_with(config, speed, name, None).await
    }

    /// As [`Self::start`], each flight assembled in the [`LabEnv`] `lab_env` makes (emulated
    /// dongles, tweaked simulated drones).
    pub async fn start_with(
        config: LabConfig,
        speed: f64,
        name: &str,
        lab_env: Option<LabEnvMaker>,
    ) -> Self {
        let recordings = scratch(name).join("recordings");
        let daemon = Daemon::bind(ServeConfig {
            bind: "127.0.0.1:0".parse().unwrap(),
            token: Some(TOKEN.into()),
            station: StationOptions {
                config,
                lab_name: "test lab".into(),
                speed,
                recordings: recordings.clone(),
                lab_env,
            },
        })
        .await
        .expect("bind a loopback port");
        let addr = daemon.local_addr();
        let (stop, stopped) = oneshot::channel::<()>();
        let task = tokio::spawn(daemon.run(async move {
            let _ = stopped.await;
        }));
        Self {
            addr,
            recordings,
            client: reqwest::Client::builder()
                .timeout(Duration::from_secs(120))
                .build()
                .unwrap(),
            stop: Some(stop),
            task: Some(task),
        }
    }

    pub fn url(&self, path: &str) -> String {
        format!("http://{}{path}", self.addr)
    }

    /// A GET's whole response, for bodies that are not JSON.
    pub async fn get_raw(&self, path: &str) -> reqwest::Response {
        self.client.get(self.url(path)).send().await.expect("GET")
    }

    pub async fn get(&self, path: &str) -> (u16, Value) {
        let r = self.client.get(self.url(path)).send().await.expect("GET");
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    /// A POST with the token.
    pub async fn post(&self, path: &str, body: Value) -> (u16, Value) {
        let r = self
            .client
            .post(self.url(path))
            .bearer_auth(TOKEN)
            .json(&body)
            .send()
            .await
            .expect("POST");
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    /// Plans a shipped scenario; its plan id.
    pub async fn plan(&self, name: &str) -> u64 {
        let (status, body) = self.post("/api/plans", json!({ "name": name })).await;
        assert_eq!(status, 201, "{body}");
        body["id"].as_u64().expect("plan id")
    }

    /// Polls flight `id` until `done(state)`, for at most `limit`.
    pub async fn wait_state(&self, id: u64, limit: Duration, done: impl Fn(&str) -> bool) -> Value {
        let until = Instant::now() + limit;
        loop {
            let (status, body) = self.get(&format!("/api/flights/{id}")).await;
            assert_eq!(status, 200, "{body}");
            if done(body["state"].as_str().unwrap_or("")) {
                return body;
            }
            assert!(
                Instant::now() < until,
                "flight {id} still {} after {limit:?}",
                body["state"]
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    /// Stops the daemon as a signal would, and waits for it to return.
    pub async fn stop(mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(task) = self.task.take() {
            task.await.expect("daemon task").expect("daemon ran");
        }
    }
}

pub fn is_final(state: &str) -> bool {
    matches!(state, "done" | "aborted" | "emergency_stopped")
}
