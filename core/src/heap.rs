//! How a node process's heap treats memory it frees: kept for the next frame.
//!
//! A node is a frame loop that allocates and frees the same buffers every frame. glibc's
//! malloc hands freed blocks over 128 KiB back to the kernel (munmap), and trims the heap
//! once its free top grows past its threshold, so the next frame faults every page back in,
//! zeroed by the kernel: the camera simulator took about 950 such faults a frame
//! (`tools/bench/budget.sh`, docs/bench/heap-and-clouds). Keeping freed memory holds the
//! process's resident set at its loop's high-water mark, which it reaches every frame anyway.
//!
//! `GRADEFLOW_HEAP=system` leaves the C library's defaults: the control a benchmark runs
//! beside the policy (`tools/bench/budget.sh` passes it through to every node).

use crate::error::{Error, Result};

/// The environment variable that chooses the policy: `retain` (the default) or `system`.
pub const HEAP_ENV: &str = "GRADEFLOW_HEAP";

/// What a node's heap does with memory it frees.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeapPolicy {
    /// Keep it for the next frame: blocks up to 32 MiB come from the heap, whose top is
    /// never trimmed below 1 GiB.
    Retain,
    /// The C library's defaults.
    System,
}

impl HeapPolicy {
    /// The policy [`HEAP_ENV`] names; unset or empty is [`HeapPolicy::Retain`].
    pub fn from_env() -> Result<HeapPolicy> {
        HeapPolicy::parse(std::env::var(HEAP_ENV).ok().as_deref())
    }

    /// The policy a value of [`HEAP_ENV`] names (`None`: unset).
    fn parse(value: Option<&str>) -> Result<HeapPolicy> {
        match value {
            None | Some("") | Some("retain") => Ok(HeapPolicy::Retain),
            Some("system") => Ok(HeapPolicy::System),
            Some(other) => Err(Error::configuration(format!(
                "{HEAP_ENV}={other:?}: expected \"retain\" or \"system\""
            ))),
        }
    }

    /// Apply the policy to this process's allocator. Where the C library is not glibc, or
    /// it refuses a setting, the process keeps the library's behaviour and this says so.
    pub fn apply(self) {
        if self == HeapPolicy::Retain && !retain_freed_memory() {
            tracing::warn!(
                "the C library refused to keep freed memory; frames may fault it back in"
            );
        }
    }
}

/// glibc's largest mmap threshold (`HEAP_MAX_SIZE / 2` on 64-bit): bigger blocks are mapped
/// whatever the setting.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const MMAP_THRESHOLD: libc::c_int = 32 << 20;
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const TRIM_THRESHOLD: libc::c_int = 1 << 30;

/// Raise glibc's mmap and trim thresholds (which also stops it adapting them); true when
/// both settings took.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn retain_freed_memory() -> bool {
    // SAFETY: mallopt only sets allocator parameters; it is safe to call at any time.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
            && libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn retain_freed_memory() -> bool {
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_policy_is_named_by_its_variable_and_a_typo_is_refused() {
        assert_eq!(HeapPolicy::parse(None).unwrap(), HeapPolicy::Retain);
        assert_eq!(HeapPolicy::parse(Some("")).unwrap(), HeapPolicy::Retain);
        assert_eq!(
            HeapPolicy::parse(Some("system")).unwrap(),
            HeapPolicy::System
        );
        let refused = HeapPolicy::parse(Some("sytem")).unwrap_err();
        assert!(
            refused.to_string().contains("GRADEFLOW_HEAP=\"sytem\""),
            "{refused}"
        );
    }
}
