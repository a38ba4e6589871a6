//! The samples' flag words: typed sets of bits over a plain `u32`, so the layout (and the
//! Python mirror, and every recording's JSON) is what it was, and a reach flag cannot be
//! tested on a sample's flags. Bits a newer build sets are kept as they are (`const _ = !0`).

use iceoryx2::prelude::ZeroCopySend;

/// Bits of a sample's `flags` (bodies, estimates, hand-in-object samples, predictions,
/// commands).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(transparent)]
pub struct SampleFlags(u32);

bitflags::bitflags! {
    impl SampleFlags: u32 {
        /// The pose is a real measurement (a rigid body tracked, an estimate available); on a
        /// prediction or a command: it may be acted on.
        const VALID = 1 << 0;
        /// The object pose used for this sample was older than the edge's maximum age.
        const STALE = 1 << 1;
        /// The input carried a NaN or a non-unit quaternion; the pose fields are not to be used.
        const REJECTED_INPUT = 1 << 2;
        /// Gaussian noise was added to the pose (robustness runs).
        const AUGMENTED = 1 << 3;
        const _ = !0;
    }
}

/// Bits of [`crate::ReachState::flags`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(transparent)]
pub struct ReachFlags(u32);

bitflags::bitflags! {
    impl ReachFlags: u32 {
        /// A reach has been recognised (causally, from kinematics) and the fields describe it.
        const IN_REACH = 1 << 0;
        /// The reach has reached contact: the fused answer no longer changes.
        const AT_CONTACT = 1 << 1;
        /// The commit rule has committed to `committed_preshape`: a controller may act on it.
        const COMMITTED = 1 << 2;
        /// The commitment changed at this sample (the evidence reversed strongly).
        const FLIPPED = 1 << 3;
        /// `time_to_contact_s` holds an estimate (a model with a sequence head).
        const HAS_TIME_TO_CONTACT = 1 << 4;
        const _ = !0;
    }
}

// SAFETY: both are `#[repr(transparent)]` over a `u32`: plain data, no pointers, valid for every
// bit pattern, so any process may read them from shared memory.
unsafe impl ZeroCopySend for SampleFlags {}
// SAFETY: as above.
unsafe impl ZeroCopySend for ReachFlags {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bits_are_the_wire_values_and_foreign_bits_survive() {
        assert_eq!(SampleFlags::VALID.bits(), 1);
        assert_eq!(SampleFlags::AUGMENTED.bits(), 8);
        assert_eq!(ReachFlags::HAS_TIME_TO_CONTACT.bits(), 16);
        let foreign = SampleFlags::from_bits_retain(0x8000_0001);
        assert!(foreign.contains(SampleFlags::VALID));
        assert_eq!((foreign & !SampleFlags::VALID).bits(), 0x8000_0000);
        assert_eq!(core::mem::size_of::<SampleFlags>(), 4);
    }
}
