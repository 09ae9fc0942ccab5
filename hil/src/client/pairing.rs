//! Which left and right image make one stereo frame. A stereo head that triggers both lenses
//! together stamps them alike; two free-running camera nodes never do, so a pair is the
//! closest right image within a slop of the left one (as ROS's `ApproximateTime` policy
//! pairs, for two topics). Never across the slop: a lens with no partner close enough waits,
//! and goes when a newer pair is taken.

/// The pair to take from the complete images' stamps (ns, ascending) of each lens: the newest
/// left image whose closest right image lies within `slop_ns` (`newest`), or the oldest such
/// (lock-step, where there is one frame at a time and none may be skipped). Ties between two
/// right images equally close go to the earlier.
pub fn pick_pair(left: &[u64], right: &[u64], slop_ns: u64, newest: bool) -> Option<(u64, u64)> {
    let partner = |l: u64| -> Option<u64> {
        right
            .iter()
            .copied()
            .filter(|r| r.abs_diff(l) <= slop_ns)
            .min_by_key(|r| (r.abs_diff(l), *r))
    };
    if newest {
        left.iter().rev().find_map(|&l| partner(l).map(|r| (l, r)))
    } else {
        left.iter().find_map(|&l| partner(l).map(|r| (l, r)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_stamps_pair_with_no_slop() {
        assert_eq!(pick_pair(&[10, 20], &[10, 20], 0, true), Some((20, 20)));
        assert_eq!(pick_pair(&[10, 20], &[10, 20], 0, false), Some((10, 10)));
        assert_eq!(pick_pair(&[10, 20], &[11, 21], 0, true), None);
    }

    #[test]
    fn the_closest_right_image_within_the_slop_is_taken() {
        // Lenses 3 ms apart at 30 Hz, slop 10 ms.
        let ms = 1_000_000;
        let left = [0, 33 * ms, 66 * ms];
        let right = [3 * ms, 36 * ms, 69 * ms];
        assert_eq!(
            pick_pair(&left, &right, 10 * ms, true),
            Some((66 * ms, 69 * ms))
        );
        // A right image nearer than another, both within the slop.
        assert_eq!(pick_pair(&[100], &[92, 97, 106], 10, true), Some((100, 97)));
    }

    #[test]
    fn never_across_the_slop() {
        // The newest left has no partner within 5: the older pair is taken, not (30, 20).
        assert_eq!(pick_pair(&[10, 30], &[12, 20], 5, true), Some((10, 12)));
        assert_eq!(pick_pair(&[30], &[20, 40], 9, true), None);
        // Exactly at the slop counts as within.
        assert_eq!(pick_pair(&[30], &[39], 9, true), Some((30, 39)));
    }

    #[test]
    fn nothing_to_pair_is_none() {
        assert_eq!(pick_pair(&[], &[1], 10, true), None);
        assert_eq!(pick_pair(&[1], &[], 10, false), None);
    }
}
