//! Smoke episodes: the blocks of the bootstrap. An episode is a maximal run of consecutive
//! frames of one building in one smoke state (clear air or smoke, from the split's
//! extinction β > 0). Frames within an episode share rooms and smoke and are strongly
//! correlated; episodes are the units a reviewer can count as roughly independent.
//!
//! Derived from the split's own arrays (`building.npy` and `smoke.npy` column 1), in the
//! order the frames were written: no column of the split says it.

/// A frame's bootstrap block: its building and its episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Block {
    /// The building seed.
    pub building: u64,
    /// The episode, numbered over the split from 0 in frame order.
    pub episode: u64,
}

/// Each frame's block, for frames in split order with their building seeds and whether the
/// frame has smoke.
pub fn blocks(buildings: &[u64], smoky: &[bool]) -> Vec<Block> {
    assert_eq!(buildings.len(), smoky.len(), "one smoke state per frame");
    let mut episode = 0;
    buildings
        .iter()
        .zip(smoky)
        .enumerate()
        .map(|(i, (&building, &s))| {
            if i > 0 && (buildings[i - 1] != building || smoky[i - 1] != s) {
                episode += 1;
            }
            Block { building, episode }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_episode_ends_where_the_building_or_the_smoke_state_changes() {
        let b = [7, 7, 7, 7, 8, 8, 8, 7];
        let s = [false, false, true, true, true, false, false, false];
        let e: Vec<u64> = blocks(&b, &s).iter().map(|b| b.episode).collect();
        // Building 8 starting in smoke is a new episode although the smoke goes on, and
        // building 7 coming back is one too.
        assert_eq!(e, [0, 0, 1, 1, 2, 3, 3, 4]);
        assert_eq!(blocks(&b, &s)[4].building, 8);
        assert!(blocks(&[], &[]).is_empty());
    }
}
