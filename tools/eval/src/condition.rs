//! The smoke strata of the paper and the groups of frames a table reports.

use serde::{Deserialize, Serialize};

/// The smoke stratum of a frame, from the IR particle reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Condition {
    /// IR below the clear-air threshold.
    Clear,
    /// IR below 2000.
    Light,
    /// IR from 2000 to 4000.
    Medium,
    /// IR of 4000 and more.
    Heavy,
}

impl Condition {
    /// Every stratum, from clear to heavy.
    pub const ALL: [Condition; 4] = [
        Condition::Clear,
        Condition::Light,
        Condition::Medium,
        Condition::Heavy,
    ];

    /// `ir` is the MAX30105-style reading (the camera's `smoke[0]`); clear air reads its
    /// baseline (400 in the simulator), `clear_below` separates it from light smoke.
    pub fn from_ir(ir: f32, clear_below: f32) -> Condition {
        if ir < clear_below {
            Condition::Clear
        } else if ir < 2000.0 {
            Condition::Light
        } else if ir < 4000.0 {
            Condition::Medium
        } else {
            Condition::Heavy
        }
    }

    /// The stratum's name in records and tables.
    pub fn name(self) -> &'static str {
        match self {
            Condition::Clear => "clear",
            Condition::Light => "light",
            Condition::Medium => "medium",
            Condition::Heavy => "heavy",
        }
    }
}

/// A group of frames a table reports: one stratum, smoke (medium and heavy, IR ≥ 2000, as
/// the paper's Table 2), or all frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Group {
    /// Every frame.
    All,
    /// The clear stratum.
    Clear,
    /// Medium and heavy smoke together.
    Smoke,
    /// The light stratum.
    Light,
    /// The medium stratum.
    Medium,
    /// The heavy stratum.
    Heavy,
}

impl Group {
    /// Every group, in table row order.
    pub const ALL: [Group; 6] = [
        Group::All,
        Group::Clear,
        Group::Smoke,
        Group::Light,
        Group::Medium,
        Group::Heavy,
    ];

    /// The group of exactly one stratum.
    pub fn of(c: Condition) -> Group {
        match c {
            Condition::Clear => Group::Clear,
            Condition::Light => Group::Light,
            Condition::Medium => Group::Medium,
            Condition::Heavy => Group::Heavy,
        }
    }

    /// Whether frames of stratum `c` belong to the group.
    pub fn contains(self, c: Condition) -> bool {
        match self {
            Group::All => true,
            Group::Clear => c == Condition::Clear,
            Group::Smoke => matches!(c, Condition::Medium | Condition::Heavy),
            Group::Light => c == Condition::Light,
            Group::Medium => c == Condition::Medium,
            Group::Heavy => c == Condition::Heavy,
        }
    }

    /// The group's name in table rows.
    pub fn name(self) -> &'static str {
        match self {
            Group::All => "all",
            Group::Clear => "clear",
            Group::Smoke => "smoke",
            Group::Light => "light",
            Group::Medium => "medium",
            Group::Heavy => "heavy",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strata_follow_the_ir_thresholds_and_smoke_is_medium_and_heavy() {
        let c = |ir| Condition::from_ir(ir, 500.0);
        assert_eq!(
            [c(400.0), c(500.0), c(1999.0), c(2000.0), c(4000.0)],
            [
                Condition::Clear,
                Condition::Light,
                Condition::Light,
                Condition::Medium,
                Condition::Heavy
            ]
        );
        let smoke: Vec<_> = Condition::ALL
            .into_iter()
            .filter(|&c| Group::Smoke.contains(c))
            .collect();
        assert_eq!(smoke, [Condition::Medium, Condition::Heavy]);
        for c in Condition::ALL {
            assert!(Group::of(c).contains(c) && Group::All.contains(c));
            assert_eq!(Group::of(c).name(), c.name());
        }
    }
}
