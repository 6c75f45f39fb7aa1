//! Configuring the IWR1843 over its CLI UART, as mmWave Studio's and xwr's scripts do: each
//! line of a profile (`sensorStop`, `flushCfg`, `profileCfg …`, …, `sensorStart`) is sent
//! and must be answered with `Done` before the next one; an `Error` answer or silence stops
//! the sequence with the line that failed.

use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::time::Duration;

/// Why configuring the radar stopped: the port, the profile file, or the line that failed.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The serial port cannot be opened.
    #[error("{port}: {source}")]
    Open {
        /// The port (e.g. `/dev/ttyACM0`).
        port: String,
        /// Why it cannot be opened.
        source: serialport::Error,
    },
    /// The profile file cannot be read.
    #[error("{}: {source}", path.display())]
    Profile {
        /// The profile file.
        path: std::path::PathBuf,
        /// Why it cannot be read.
        source: std::io::Error,
    },
    /// A command was refused, went unanswered, or could not be sent.
    #[error("{port}: line {line} `{command}`: {message}")]
    Command {
        /// The port.
        port: String,
        /// The command's line in the profile (from 1).
        line: usize,
        /// The command as sent.
        command: String,
        /// What went wrong.
        message: String,
    },
}

/// Send every command of `profile` (comments `%` and blank lines skipped) to the radar CLI
/// at `port`; returns how many commands were accepted.
pub fn configure(port: &str, profile: &Path, timeout: Duration) -> Result<usize, CliError> {
    let text = std::fs::read_to_string(profile).map_err(|source| CliError::Profile {
        path: profile.to_path_buf(),
        source,
    })?;
    let serial = serialport::new(port, 115_200)
        .timeout(timeout)
        .open()
        .map_err(|source| CliError::Open {
            port: port.into(),
            source,
        })?;
    let mut writer = serial.try_clone().map_err(|source| CliError::Open {
        port: port.into(),
        source,
    })?;
    let mut reader = BufReader::new(serial);
    let mut sent = 0;
    for (i, raw) in text.lines().enumerate() {
        let command = raw.trim();
        if command.is_empty() || command.starts_with('%') {
            continue;
        }
        let fail = |message: String| CliError::Command {
            port: port.into(),
            line: i + 1,
            command: command.into(),
            message,
        };
        writer
            .write_all(format!("{command}\n").as_bytes())
            .map_err(|e| fail(format!("write failed: {e}")))?;
        loop {
            let mut answer = String::new();
            match reader.read_line(&mut answer) {
                Ok(0) => return Err(fail("the port closed".into())),
                Ok(_) if answer.contains("Done") => break,
                Ok(_) if answer.contains("Error") => {
                    return Err(fail(format!("radar answered {:?}", answer.trim())));
                }
                // Echoes and the prompt come back too; keep reading until the verdict.
                Ok(_) => continue,
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {
                    return Err(fail(format!("no answer within {timeout:?}")));
                }
                Err(e) => return Err(fail(format!("read failed: {e}"))),
            }
        }
        sent += 1;
    }
    Ok(sent)
}
