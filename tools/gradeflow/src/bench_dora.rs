//! The dora-rs transports of `gradeflow bench`: one turn is a two-node dataflow
//! (`tools/bench/dora/dataflow.yml.in`) run by `dora run`, its nodes either the Python
//! peer (`tools/bench/dora/peer.py`, dora-rs 1.1's Python API) or the Rust one
//! (`tools/bench/peers/dora-peer`, `dora-node-api` 1.1); the schedule and arithmetic are
//! every transport's (`gradeflow_bench_protocol`).

use anyhow::{Context, Result, bail};
use gradeflow_bench_protocol::{PeerParams, PeerResult, Role};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The two-node dataflow, placeholders in braces.
const DATAFLOW: &str = include_str!("../../bench/dora/dataflow.yml.in");
/// zenoh settings that make dora's burst lossless (see tools/bench/dora/README.md).
const ZENOH_OVERLAY: &str = include_str!("../../bench/dora/zenoh-overlay.json5");

/// Where dora and one kind of peer node are.
pub struct Dora {
    /// The `dora` CLI (PyPI `dora-rs-cli`).
    cli: PathBuf,
    /// The node program, absolute: a Python interpreter or the dora-peer binary.
    program: PathBuf,
    /// Its arguments before the peer parameters (the Python peer's script).
    lead: Vec<String>,
}

impl Dora {
    /// The Python peer, on the `python` of dora's virtual environment, its files in `dir`;
    /// an error saying how to install what is missing.
    pub fn python(cli: Option<&Path>, dir: &Path) -> Result<Dora> {
        let cli = find_cli(cli)?;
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
        let script = dir.join("peer.py").display().to_string();
        Ok(Dora {
            cli,
            program: python,
            lead: vec![script],
        })
    }

    /// The Rust peer, `dora-peer` in `peers_bin`; an error saying how to install dora or
    /// build the peer when one is missing.
    pub fn rust(cli: Option<&Path>, peers_bin: &Path) -> Result<Dora> {
        Ok(Dora {
            cli: find_cli(cli)?,
            program: crate::bench::peer_binary(peers_bin, "dora-peer")?,
            lead: vec![],
        })
    }

    /// The dataflow of the turn `p` (either role), the receiver writing to `result`.
    fn dataflow(&self, p: &PeerParams, result: &Path) -> String {
        let args = |role: Role| {
            let mut args = self.lead.clone();
            args.extend(p.with_role(role).to_args());
            args.join(" ")
        };
        let rx_args = format!("{} --result {}", args(Role::Rx), result.display());
        // The sender's shared-memory pool holds 16 messages with dora's framing; dora's
        // default, 8 MiB, would send a 16 MiB message through its daemon, copied.
        let pool = (16 * (p.bytes + p.bytes / 8 + 4096)).max(8 << 20);
        let values = [
            ("program", self.program.display().to_string()),
            ("tx_args", args(Role::Tx)),
            ("rx_args", rx_args),
            ("queue", p.total().to_string()),
            ("pool", pool.to_string()),
        ];
        values.iter().fold(DATAFLOW.to_string(), |t, (k, v)| {
            t.replace(&format!("{{{k}}}"), v)
        })
    }

    /// One turn, its files (dataflow, log, result) in `work` named after `tag`.
    pub fn measure(&self, p: &PeerParams, work: &Path, tag: &str) -> Result<PeerResult> {
        let result = work.join(format!("{tag}.json"));
        let yml = work.join(format!("{tag}.yml"));
        std::fs::write(&yml, self.dataflow(p, &result))?;
        let overlay = work.join("zenoh-overlay.json5");
        std::fs::write(&overlay, ZENOH_OVERLAY)?;
        let log_path = work.join(format!("{tag}.log"));
        let log = std::fs::File::create(&log_path)?;
        let mut child = Command::new(&self.cli)
            .arg("run")
            .arg(&yml)
            .current_dir(work)
            // dora takes the overlay only from its own environment, not the dataflow's.
            .env("DORA_ZENOH_CONFIG_OVERLAY", &overlay)
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log)
            .spawn()
            .with_context(|| format!("cannot start {}", self.cli.display()))?;
        let deadline = Instant::now()
            + Duration::from_secs(30)
            + Duration::from_micros(2 * (p.warmup + p.count) * p.period_us);
        let status = loop {
            if let Some(s) = child.try_wait()? {
                break s;
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                let _ = child.wait();
                bail!(
                    "dora run did not finish in time (log: {})",
                    log_path.display()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        if !status.success() {
            bail!(
                "dora run failed ({status}); its log: {}",
                log_path.display()
            );
        }
        let text = std::fs::read(&result).context("the dora receiver wrote no result")?;
        serde_json::from_slice(&text).context("bad dora receiver output")
    }
}

/// `cli`, else `dora` on PATH, or an error saying how to install it.
fn find_cli(cli: Option<&Path>) -> Result<PathBuf> {
    match cli {
        Some(c) if c.is_file() => Ok(c.to_path_buf()),
        Some(c) => bail!("no dora CLI at {}: {INSTALL}", c.display()),
        None => gradeflow_core::graph::exec::on_path("dora").context(INSTALL),
    }
}

const INSTALL: &str = "dora-rs is not installed: python3 -m venv /opt/dora && \
    /opt/dora/bin/pip install dora-rs==1.1.0 dora-rs-cli==1.1.0 numpy pyarrow, then pass \
    --dora /opt/dora/bin/dora (or put it on PATH)";

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> PeerParams {
        PeerParams {
            role: Role::Rx,
            bytes: 1 << 20,
            count: 25,
            warmup: 20,
            burst: 256,
            period_us: 1024,
        }
    }

    fn rust_peer() -> Dora {
        Dora {
            cli: "/opt/dora/bin/dora".into(),
            program: "/repo/target/peers/release/dora-peer".into(),
            lead: vec![],
        }
    }

    #[test]
    fn dataflow_fills_every_placeholder() {
        let yml = rust_peer().dataflow(&params(), Path::new("/tmp/t.json"));
        let body: String = yml
            .lines()
            .filter(|l| !l.trim_start().starts_with('#'))
            .collect();
        assert!(!body.contains('{') && !body.contains('}'), "{yml}");
        assert!(
            yml.contains("path: /repo/target/peers/release/dora-peer"),
            "{yml}"
        );
        assert!(yml.contains(
            "args: --role tx --bytes 1048576 --count 25 --warmup 20 --burst 256 --period-us 1024\n"
        ));
        assert!(yml.contains("--role rx --bytes 1048576 --count 25 --warmup 20 --burst 256 --period-us 1024 --result /tmp/t.json\n"));
        assert!(yml.contains("queue_size: 301"));
        // 16 * (1 MiB + 128 KiB + 4 KiB), above dora's 8 MiB default.
        assert!(yml.contains("shared_memory_pool_size: 18939904"));
    }

    #[test]
    fn python_peer_args_start_with_its_script() {
        let mut dora = rust_peer();
        dora.program = "/venv/bin/python".into();
        dora.lead = vec!["/repo/tools/bench/dora/peer.py".into()];
        let yml = dora.dataflow(&params(), Path::new("/tmp/t.json"));
        assert!(
            yml.contains("args: /repo/tools/bench/dora/peer.py --role tx"),
            "{yml}"
        );
    }

    #[test]
    fn a_missing_cli_or_peer_says_how_to_get_it() {
        let err = Dora::rust(Some(Path::new("/nonexistent/dora")), Path::new("/tmp"))
            .err()
            .expect("no CLI there");
        assert!(err.to_string().contains("pip install dora-rs"), "{err}");
        let cli = std::env::current_exe().expect("test binary");
        let err = Dora::rust(Some(&cli), Path::new("/nonexistent"))
            .err()
            .expect("no peer there");
        let text = err.to_string();
        assert!(text.contains("/nonexistent/dora-peer"), "{text}");
        assert!(
            text.contains("--manifest-path tools/bench/peers/Cargo.toml --target-dir target/peers"),
            "{text}"
        );
    }
}
