//! The restart policy: what happens to a node whose process exited. Pure, so every rule is
//! tested here without processes.

use super::process::ExitStatus;
use crate::error::ExitClass;
use crate::graph::{RestartPolicy, RestartSpec};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// A node that ran this long before failing starts its backoff afresh.
const BACKOFF_RESET_AFTER: Duration = Duration::from_secs(30);

/// What the policy decides for an exited process.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) enum Verdict {
    /// It finished (exit 0) and is not started again.
    Finished,
    /// The graph fails because of it, for this reason.
    Fail(String),
    /// Start it again after this delay.
    RestartIn(Duration),
}

/// How the process ended, as the policy needs it.
pub(super) struct Exit {
    pub status: ExitStatus,
    /// The node had sent its end of stream (it finished, rather than died).
    pub finished_stream: bool,
    /// The graph is draining to a frame limit, so finished nodes stay finished.
    pub draining: bool,
    /// How long the incarnation ran.
    pub ran_for: Duration,
    /// The last error line it logged, if any.
    pub last_error: Option<String>,
}

/// A node's restart history: the restarts inside the policy's window and the failures in a
/// row that its backoff doubles with.
#[derive(Debug, Default)]
pub(super) struct History {
    recent: VecDeque<Instant>,
    consecutive_failures: u32,
}

impl History {
    /// Restarts counted in the current window.
    pub fn recent(&self) -> usize {
        self.recent.len()
    }

    /// Record a restart happening `now`.
    pub fn restarted(&mut self, now: Instant) {
        self.recent.push_back(now);
    }

    /// Apply `policy` to `exit` at `now`.
    pub fn decide(&mut self, policy: &RestartSpec, exit: &Exit, now: Instant) -> Verdict {
        let ok = exit.status.success();
        // A configuration error is never restarted: the next start would meet it again.
        let configuration = matches!(
            exit.status,
            ExitStatus::Code(code) if ExitClass::of_code(code) == ExitClass::Configuration
        );
        let wants_restart = match policy.policy {
            _ if configuration => false,
            RestartPolicy::Never => false,
            RestartPolicy::OnFailure => !ok,
            // A node that finished its stream is not restarted, even under `always`.
            RestartPolicy::Always => !(ok && (exit.draining || exit.finished_stream)),
        };
        let because = exit
            .last_error
            .as_ref()
            .map(|e| format!(": {e}"))
            .unwrap_or_default();
        if !wants_restart {
            return if ok {
                Verdict::Finished
            } else if configuration {
                Verdict::Fail(format!("configuration error, not restarted{because}"))
            } else {
                Verdict::Fail(format!(
                    "{} (restart policy {:?}){because}",
                    exit.status, policy.policy
                ))
            };
        }
        let window = Duration::from_secs(policy.restart_window_s);
        while self
            .recent
            .front()
            .is_some_and(|t| now.saturating_duration_since(*t) > window)
        {
            self.recent.pop_front();
        }
        if self.recent.len() as u32 >= policy.max_restarts {
            return Verdict::Fail(format!(
                "{} after {} restarts within {} s (max_restarts reached){because}",
                exit.status,
                self.recent.len(),
                policy.restart_window_s
            ));
        }
        if exit.ran_for > BACKOFF_RESET_AFTER {
            self.consecutive_failures = 0;
        }
        let backoff = policy
            .backoff_ms
            .saturating_mul(1u64 << self.consecutive_failures.min(16))
            .min(policy.max_backoff_ms);
        self.consecutive_failures += 1;
        Verdict::RestartIn(Duration::from_millis(backoff))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy(policy: RestartPolicy) -> RestartSpec {
        RestartSpec {
            policy,
            max_restarts: 3,
            restart_window_s: 10,
            backoff_ms: 100,
            max_backoff_ms: 350,
        }
    }

    fn exit(status: ExitStatus) -> Exit {
        Exit {
            status,
            finished_stream: false,
            draining: false,
            ran_for: Duration::from_secs(1),
            last_error: Some("param \"rate_hz\": must be > 0".into()),
        }
    }

    const CONFIG: ExitStatus = ExitStatus::Code(ExitClass::CONFIGURATION_CODE as i32);

    #[test]
    fn a_configuration_error_fails_the_graph_under_every_policy() {
        for p in [
            RestartPolicy::Never,
            RestartPolicy::OnFailure,
            RestartPolicy::Always,
        ] {
            let v = History::default().decide(&policy(p), &exit(CONFIG), Instant::now());
            assert_eq!(
                v,
                Verdict::Fail(
                    "configuration error, not restarted: param \"rate_hz\": must be > 0".into()
                )
            );
        }
    }

    #[test]
    fn a_crash_backs_off_doubling_up_to_the_cap_then_max_restarts_fails() {
        let (p, now) = (policy(RestartPolicy::OnFailure), Instant::now());
        let mut h = History::default();
        let crash = exit(ExitStatus::Signal(libc::SIGKILL));
        let mut delays = vec![];
        while let Verdict::RestartIn(d) = h.decide(&p, &crash, now) {
            delays.push(d.as_millis());
            h.restarted(now);
        }
        assert_eq!(delays, [100, 200, 350]);
        assert_eq!(
            h.decide(&p, &crash, now),
            Verdict::Fail(
                "killed by signal 9 (SIGKILL) after 3 restarts within 10 s (max_restarts \
                 reached): param \"rate_hz\": must be > 0"
                    .into()
            )
        );
    }

    #[test]
    fn restarts_older_than_the_window_no_longer_count() {
        let (p, start) = (policy(RestartPolicy::Always), Instant::now());
        let mut h = History::default();
        let crash = exit(ExitStatus::Code(1));
        for _ in 0..3 {
            assert!(matches!(h.decide(&p, &crash, start), Verdict::RestartIn(_)));
            h.restarted(start);
        }
        assert!(matches!(h.decide(&p, &crash, start), Verdict::Fail(_)));
        let later = start + Duration::from_secs(11);
        assert!(matches!(h.decide(&p, &crash, later), Verdict::RestartIn(_)));
        assert_eq!(h.recent(), 0);
    }

    #[test]
    fn a_long_run_resets_the_backoff() {
        let (p, now) = (policy(RestartPolicy::OnFailure), Instant::now());
        let mut h = History::default();
        let mut crash = exit(ExitStatus::Code(1));
        assert_eq!(
            h.decide(&p, &crash, now),
            Verdict::RestartIn(Duration::from_millis(100))
        );
        assert_eq!(
            h.decide(&p, &crash, now),
            Verdict::RestartIn(Duration::from_millis(200))
        );
        crash.ran_for = Duration::from_secs(31);
        assert_eq!(
            h.decide(&p, &crash, now),
            Verdict::RestartIn(Duration::from_millis(100))
        );
    }

    #[test]
    fn exit_zero_finishes_unless_always_restarts_a_node_that_did_not_end_its_stream() {
        let now = Instant::now();
        let clean = exit(ExitStatus::Code(0));
        for p in [RestartPolicy::Never, RestartPolicy::OnFailure] {
            assert_eq!(
                History::default().decide(&policy(p), &clean, now),
                Verdict::Finished
            );
        }
        let always = policy(RestartPolicy::Always);
        assert!(matches!(
            History::default().decide(&always, &clean, now),
            Verdict::RestartIn(_)
        ));
        let ended = Exit {
            finished_stream: true,
            ..exit(ExitStatus::Code(0))
        };
        assert_eq!(
            History::default().decide(&always, &ended, now),
            Verdict::Finished
        );
        let draining = Exit {
            draining: true,
            ..exit(ExitStatus::Code(0))
        };
        assert_eq!(
            History::default().decide(&always, &draining, now),
            Verdict::Finished
        );
    }

    #[test]
    fn a_failure_under_never_names_the_status_and_the_policy() {
        let v = History::default().decide(
            &policy(RestartPolicy::Never),
            &exit(ExitStatus::Code(1)),
            Instant::now(),
        );
        assert_eq!(
            v,
            Verdict::Fail(
                "exit status 1 (restart policy Never): param \"rate_hz\": must be > 0".into()
            )
        );
    }
}
