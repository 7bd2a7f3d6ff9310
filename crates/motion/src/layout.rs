//! The 73 feature channels of a frame (spec §1.3), as named ranges. No other module slices channels
//! by number.
//!
//! | channels | content |
//! |---|---|
//! | 0–65 | 22 joints × (x, y, z): x, z in the character's root frame, y above the floor |
//! | 0–2 | the reference joint, always 0 |
//! | 66, 67 | root velocity x, z in the root frame, units per frame |
//! | 68 | root yaw velocity, radians per frame |
//! | 69–72 | foot contacts: left heel, left toe, right heel, right toe, in {0, 1} |

use std::ops::Range;

use crate::canonical::{self, JOINTS};

pub const CHANNELS: usize = 73;

/// Every joint position, the reference joint included.
pub const POSITIONS: Range<usize> = 0..3 * JOINTS;
/// The reference joint, always zero.
pub const REFERENCE: Range<usize> = 0..3;
/// Root velocity (x, z).
pub const ROOT_VELOCITY: Range<usize> = 66..68;
/// Root yaw velocity.
pub const ROOT_YAW: usize = 68;
/// Root velocity and yaw velocity together, the trajectory a path describes.
pub const ROOT_MOTION: Range<usize> = 66..69;
/// Foot contacts, in [`CONTACT_JOINTS`] order.
pub const CONTACTS: Range<usize> = 69..73;
/// The joints whose contacts are the four contact channels: left heel, left toe, right heel, right toe.
pub const CONTACT_JOINTS: [usize; 4] = [
    canonical::joint::LEFT_FOOT,
    canonical::joint::LEFT_TOE,
    canonical::joint::RIGHT_FOOT,
    canonical::joint::RIGHT_TOE,
];
/// Contact height thresholds of [`CONTACT_JOINTS`] (heel 3.0, toe 2.0 units; spec §0 #11).
pub const CONTACT_HEIGHTS: [f32; 4] = [3.0, 2.0, 3.0, 2.0];
/// Squared per-frame displacement below which a foot may be in contact (at 60 fps).
pub const CONTACT_SPEED2: f32 = 0.05;

/// The three channels of canonical joint `j`.
pub const fn joint(j: usize) -> Range<usize> {
    3 * j..3 * j + 3
}

/// Every bone of the canonical skeleton below the hips, as `(joint, its x channel, its parent's x
/// channel)`, the joint being the one the bone ends at (y and z follow each x).
pub fn bones() -> impl Iterator<Item = (usize, usize, usize)> {
    (2..JOINTS).filter_map(|j| canonical::PARENTS[j].map(|parent| (j, joint(j).start, joint(parent).start)))
}

/// Channels of the foot joints (heels and toes), which the normalisation weights by 1/0.9.
pub fn foot_channels() -> impl Iterator<Item = usize> {
    CONTACT_JOINTS.into_iter().flat_map(joint)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ranges_tile_the_frame() {
        assert_eq!(POSITIONS.end, ROOT_VELOCITY.start);
        assert_eq!(ROOT_VELOCITY.end, ROOT_YAW);
        assert_eq!(ROOT_YAW + 1, CONTACTS.start);
        assert_eq!(CONTACTS.end, CHANNELS);
        // The original's foot channels [12..17, 24..29].
        let feet: Vec<usize> = foot_channels().collect();
        assert_eq!(feet, (12..18).chain(24..30).collect::<Vec<_>>());
    }
}
