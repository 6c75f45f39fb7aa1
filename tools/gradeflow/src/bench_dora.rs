//! The dora-rs transport of `gradeflow bench ipc`: one turn is a two-node dataflow
//! (`tools/bench/dora/`, Python nodes on dora-rs 1.1's Python API) run by `dora run`, the
//! peer's schedule and arithmetic the same as every other transport's.

use crate::bench::PeerResult;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Where dora and its peer are.
pub struct Dora {
    /// The `dora` CLI (PyPI `dora-rs-cli`).
    pub cli: PathBuf,
    /// The interpreter of the peer nodes, with `dora-rs` and numpy installed.
    pub python: PathBuf,
    /// `tools/bench/dora`: the peer script, the dataflow template and the Zenoh overlay.
    pub dir: PathBuf,
}

impl Dora {
    /// dora as installed beside `cli` (its virtual environment's `python`), with the
    /// bench's files in `dir`; an error saying how to install what is missing.
    pub fn find(cli: Option<&Path>, dir: &Path) -> Result<Dora> {
        let cli = match cli {
            Some(c) => c.to_path_buf(),
            None => gradeflow_core::graph::exec::on_path("dora").context(INSTALL)?,
        };
        let python = cli.with_file_name("python");
        if !python.is_file() {
            bail!("no python beside {}: {INSTALL}", cli.display());
        }
        let dir = std::fs::canonicalize(dir).with_context(|| {
            format!(
                "{}: the dora bench files (run from the repository root, or pass --dora-dir)",
                dir.display()
            )
        })?;
        Ok(Dora { cli, python, dir })
    }

    /// One turn: `count` timed messages of `bytes` after `warmup`, then `burst`.
    pub fn measure(
        &self,
        bytes: usize,
        (count, warmup, burst, period_us): (u64, u64, u64, u64),
        work: &Path,
        tag: &str,
    ) -> Result<PeerResult> {
        let template = std::fs::read_to_string(self.dir.join("dataflow.yml.in"))?;
        let result = work.join(format!("{tag}.json"));
        // The sender's shared-memory pool holds 16 messages with dora's framing; dora's
        // default, 8 MiB, would send a 16 MiB message through its daemon, copied.
        let pool = (16 * (bytes + bytes / 8 + 4096)).max(8 << 20);
        let values = [
            ("python", self.python.display().to_string()),
            ("dir", self.dir.display().to_string()),
            ("bytes", bytes.to_string()),
            ("count", count.to_string()),
            ("warmup", warmup.to_string()),
            ("burst", burst.to_string()),
            ("period_us", period_us.to_string()),
            ("result", result.display().to_string()),
            ("queue", (warmup + count + burst).to_string()),
            ("pool", pool.to_string()),
        ];
        let dataflow = values
            .iter()
            .fold(template, |t, (k, v)| t.replace(&format!("{{{k}}}"), v));
        let yml = work.join(format!("{tag}.yml"));
        std::fs::write(&yml, dataflow)?;
        let log = std::fs::File::create(work.join(format!("{tag}.log")))?;
        let mut child = Command::new(&self.cli)
            .arg("run")
            .arg(&yml)
            .current_dir(work)
            // dora takes the overlay only from its own environment, not the dataflow's.
            .env(
                "DORA_ZENOH_CONFIG_OVERLAY",
                self.dir.join("zenoh-overlay.json5"),
            )
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log)
            .spawn()
            .with_context(|| format!("cannot start {}", self.cli.display()))?;
        let deadline = Instant::now()
            + Duration::from_secs(30)
            + Duration::from_micros(2 * (warmup + count) * period_us);
        let status = loop {
            if let Some(s) = child.try_wait()? {
                break s;
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                let _ = child.wait();
                bail!(
                    "dora run did not finish in time (log: {tag}.log in {})",
                    work.display()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        if !status.success() {
            bail!(
                "dora run failed ({status}); its log: {}",
                work.join(format!("{tag}.log")).display()
            );
        }
        let text = std::fs::read(&result).context("the dora receiver wrote no result")?;
        serde_json::from_slice(&text).context("bad dora receiver output")
    }
}

const INSTALL: &str = "dora-rs is not installed: python3 -m venv /opt/dora && \
    /opt/dora/bin/pip install dora-rs==1.1.0 dora-rs-cli==1.1.0 numpy pyarrow, then pass \
    --dora /opt/dora/bin/dora (or put it on PATH)";
