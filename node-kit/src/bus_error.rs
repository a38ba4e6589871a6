//! How a failed bus call reads: what the node could not do, then iceoryx2's reason.
//!
//! Every bus call in node-kit goes through [`bus_error`], so the messages share one shape and
//! show the reason by its `Display` (`SendError::ConnectionBrokenSinceSenderNoLongerExists`),
//! never a `Debug` dump.

/// The error for a bus call that failed: `what` (a `format_args!`, so the hot paths format
/// nothing unless they fail), then `reason`.
pub(crate) fn bus_error(what: core::fmt::Arguments<'_>, reason: impl core::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("{what}: {reason}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reason_follows_what_failed() {
        let topic = "hand_in_object";
        let error = bus_error(format_args!("cannot send on `{topic}`"), "SendError::ConnectionCorrupted");
        assert_eq!(error.to_string(), "cannot send on `hand_in_object`: SendError::ConnectionCorrupted");
    }
}
