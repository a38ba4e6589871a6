//! `tracing` set-up shared by every binary: stderr, `RUST_LOG` filter, `info` by default.

/// Installs the subscriber once; later calls do nothing. iceoryx2's own logger is quieted to
/// warnings so its messages do not drown ours.
pub fn init_tracing() {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
}

/// An error and its causes on one line for a person: `outer: cause: root`, leaving out a cause
/// whose text the message before it already quotes (a `thiserror` message that names its
/// `source` would otherwise print the OS error twice).
pub fn error_chain(error: &anyhow::Error) -> String {
    let mut text = error.to_string();
    for cause in error.chain().skip(1) {
        let cause = cause.to_string();
        if !text.contains(&cause) {
            text.push_str(": ");
            text.push_str(&cause);
        }
    }
    text
}

#[cfg(test)]
mod chain_tests {
    #[test]
    fn a_cause_the_message_already_quotes_is_printed_once() {
        let os = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file or directory (os error 2)");
        #[derive(Debug, thiserror::Error)]
        #[error("cannot read recording x.mcap: {source}")]
        struct Read {
            source: std::io::Error,
        }
        let error = anyhow::Error::from(Read { source: os }).context("cannot read x.mcap");
        assert_eq!(
            super::error_chain(&error),
            "cannot read x.mcap: cannot read recording x.mcap: No such file or directory (os error 2)"
        );
        let plain = anyhow::anyhow!("root").context("middle").context("outer");
        assert_eq!(super::error_chain(&plain), "outer: middle: root");
    }
}
