//! The parameters every peer takes, on its command line.

use clap::{Args, ValueEnum};
use std::time::Duration;

/// Which side of the measurement a peer process is.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum, Debug)]
pub enum Role {
    /// Sends the schedule.
    Tx,
    /// Receives, measures and prints the [`crate::PeerResult`].
    Rx,
}

/// One turn's parameters, the same for every transport.
#[derive(Args, Clone, Debug, PartialEq, Eq)]
pub struct PeerParams {
    /// Which side this process is.
    #[arg(long, value_enum)]
    pub role: Role,
    /// Payload bytes per message.
    #[arg(long)]
    pub bytes: usize,
    /// Timed messages.
    #[arg(long)]
    pub count: u64,
    /// Paced messages before the timed ones, while the receiver settles.
    #[arg(long)]
    pub warmup: u64,
    /// Back-to-back messages after the timed ones, for the throughput.
    #[arg(long)]
    pub burst: u64,
    /// Pause before each paced message, in µs.
    #[arg(long)]
    pub period_us: u64,
}

impl PeerParams {
    /// The command-line arguments that parse back into these parameters.
    pub fn to_args(&self) -> Vec<String> {
        let role = match self.role {
            Role::Tx => "tx",
            Role::Rx => "rx",
        };
        [
            ("--role", role.to_string()),
            ("--bytes", self.bytes.to_string()),
            ("--count", self.count.to_string()),
            ("--warmup", self.warmup.to_string()),
            ("--burst", self.burst.to_string()),
            ("--period-us", self.period_us.to_string()),
        ]
        .into_iter()
        .flat_map(|(k, v)| [k.to_string(), v])
        .collect()
    }

    /// The same turn, from the other side.
    pub fn with_role(&self, role: Role) -> PeerParams {
        PeerParams {
            role,
            ..self.clone()
        }
    }

    /// Messages in the whole turn: warm-up, timed and burst.
    pub fn total(&self) -> u64 {
        self.warmup + self.count + self.burst
    }

    /// The send schedule: `(frame id, pause before it)`.
    pub fn schedule(&self) -> impl Iterator<Item = (u64, Duration)> + '_ {
        let paced =
            (0..self.warmup + self.count).map(|i| (i, Duration::from_micros(self.period_us)));
        let burst = (0..self.burst).map(|i| (self.warmup + self.count + i, Duration::ZERO));
        paced.chain(burst)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        p: PeerParams,
    }

    fn params() -> PeerParams {
        PeerParams {
            role: Role::Rx,
            bytes: 4096,
            count: 3,
            warmup: 2,
            burst: 4,
            period_us: 1000,
        }
    }

    #[test]
    fn args_parse_back() {
        let p = params();
        let cli = Cli::try_parse_from(std::iter::once("peer".to_string()).chain(p.to_args()))
            .expect("parses");
        assert_eq!(cli.p, p);
    }

    #[test]
    fn schedule_paces_then_bursts() {
        let s: Vec<_> = params().schedule().collect();
        assert_eq!(s.len() as u64, params().total());
        assert!(s.iter().enumerate().all(|(i, &(id, _))| id == i as u64));
        assert!(
            s[..5]
                .iter()
                .all(|&(_, d)| d == Duration::from_micros(1000))
        );
        assert!(s[5..].iter().all(|&(_, d)| d.is_zero()));
    }
}
