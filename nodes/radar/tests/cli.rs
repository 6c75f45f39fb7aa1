//! The radar CLI configuration against a fake radar on a real pseudo-terminal.

use gradeflow_radar::cli::configure;
use std::io::{BufRead, BufReader, Write};
use std::os::fd::FromRawFd;
use std::time::Duration;

/// A pty pair: the fake radar holds the master, `configure` opens the slave's path.
fn pty() -> (std::fs::File, String) {
    let (mut master, mut slave) = (0, 0);
    let mut name = [0 as libc::c_char; 128];
    // SAFETY: openpty writes two fds and a NUL-terminated name into the buffers given.
    let r = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            name.as_mut_ptr(),
            std::ptr::null(),
            std::ptr::null(),
        )
    };
    assert_eq!(r, 0, "openpty failed");
    // Raw mode on the slave so lines pass unchanged; the slave fd stays open in this process.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        libc::tcgetattr(slave, &mut t);
        libc::cfmakeraw(&mut t);
        libc::tcsetattr(slave, libc::TCSANOW, &t);
    }
    let path = unsafe { std::ffi::CStr::from_ptr(name.as_ptr()) }
        .to_string_lossy()
        .into_owned();
    (unsafe { std::fs::File::from_raw_fd(master) }, path)
}

/// Answer each line with an echo and `Done`, or `Error` for commands containing "bad";
/// report the lines received. It keeps the master open (closing it would hang up the port
/// before the last answer is read) and ends with the test process.
fn fake_radar(master: std::fs::File) -> std::sync::mpsc::Receiver<String> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut out = master.try_clone().unwrap();
        for line in BufReader::new(master).lines() {
            let Ok(line) = line else { break };
            let answer = if line.contains("bad") {
                "Error -1\n"
            } else {
                "Done\n"
            };
            // Report the line before answering it: once answered, `configure` may return
            // and the test reads the report at once.
            let reply = format!("{line}\nmmwDemo:/>{answer}");
            let _ = tx.send(line);
            let _ = out.write_all(reply.as_bytes());
        }
    });
    rx
}

#[test]
fn a_profile_is_sent_line_by_line_and_each_line_must_be_acknowledged() {
    let dir = tempfile::tempdir().unwrap();
    let profile = dir.path().join("grt-i.cfg");
    std::fs::write(&profile, "% GRT indoor\nsensorStop\nflushCfg\n\nprofileCfg 0 77 200 5.7 59 0 0 67.012 1 256 5000 0 0 30\nsensorStart\n").unwrap();
    let (master, path) = pty();
    let radar = fake_radar(master);
    assert_eq!(
        configure(&path, &profile, Duration::from_secs(2)).unwrap(),
        4
    );
    let seen: Vec<String> = radar.try_iter().collect();
    assert_eq!(
        seen,
        [
            "sensorStop",
            "flushCfg",
            "profileCfg 0 77 200 5.7 59 0 0 67.012 1 256 5000 0 0 30",
            "sensorStart"
        ]
    );
}

#[test]
fn a_refused_command_names_its_line() {
    let dir = tempfile::tempdir().unwrap();
    let profile = dir.path().join("bad.cfg");
    std::fs::write(&profile, "sensorStop\nchannelCfg bad\nsensorStart\n").unwrap();
    let (master, path) = pty();
    let _radar = fake_radar(master);
    let err = configure(&path, &profile, Duration::from_secs(2))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("line 2 `channelCfg bad`") && err.contains("Error -1"),
        "{err}"
    );
}

#[test]
fn a_missing_port_or_profile_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let profile = dir.path().join("p.cfg");
    std::fs::write(&profile, "sensorStop\n").unwrap();
    let err = configure("/dev/no-such-tty", &profile, Duration::from_millis(200))
        .unwrap_err()
        .to_string();
    assert!(err.starts_with("/dev/no-such-tty"), "{err}");
    let err = configure(
        "/dev/null",
        &dir.path().join("missing.cfg"),
        Duration::from_millis(200),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("missing.cfg"), "{err}");
}
