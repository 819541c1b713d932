//! Network plumbing shared by every client (policy servers, VLM servers): bounded reads of
//! untrusted answers, timeouts recognised through error chains, `Retry-After`, and the
//! capped exponential backoff between retries.

use std::io::Read;
use std::time::Duration;

/// Read at most `limit` bytes of `reader`; the flag tells whether it ended within them.
pub fn read_bounded(reader: impl Read, limit: u64) -> std::io::Result<(Vec<u8>, bool)> {
    let mut bytes = Vec::new();
    reader.take(limit + 1).read_to_end(&mut bytes)?;
    let complete = bytes.len() as u64 <= limit;
    if !complete {
        bytes.truncate(usize::try_from(limit).unwrap_or(usize::MAX));
    }
    Ok((bytes, complete))
}

/// Whether an I/O error is, somewhere in its chain, a timeout (reqwest's or the system's).
pub fn is_timeout_io(e: &std::io::Error) -> bool {
    if e.kind() == std::io::ErrorKind::TimedOut {
        return true;
    }
    let mut source: Option<&(dyn std::error::Error + 'static)> = e.get_ref().map(|inner| {
        let inner: &(dyn std::error::Error + 'static) = inner;
        inner
    });
    while let Some(err) = source {
        if let Some(re) = err.downcast_ref::<reqwest::Error>()
            && re.is_timeout()
        {
            return true;
        }
        if let Some(io) = err.downcast_ref::<std::io::Error>()
            && io.kind() == std::io::ErrorKind::TimedOut
        {
            return true;
        }
        source = err.source();
    }
    false
}

/// An error and its causes, `: `-separated, without repeats.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(cause) = source {
        let cause_text = cause.to_string();
        if !text.contains(&cause_text) {
            text.push_str(": ");
            text.push_str(&cause_text);
        }
        source = cause.source();
    }
    text
}

/// `Retry-After` in seconds (a non-negative number); HTTP dates are not honoured.
pub fn parse_retry_after(value: &str, cap: Duration) -> Option<Duration> {
    let secs: f64 = value.trim().parse().ok()?;
    if !(secs.is_finite() && secs >= 0.0) {
        return None;
    }
    Some(Duration::from_secs_f64(secs.min(cap.as_secs_f64())))
}

/// The wait before retry `attempt` (from 0): `min(cap, base · 2^attempt)`, or the server's
/// `Retry-After` when it sent one (capped too).
pub fn backoff(
    base: Duration,
    attempt: u32,
    cap: Duration,
    retry_after: Option<Duration>,
) -> Duration {
    retry_after
        .unwrap_or_else(|| base.saturating_mul(2u32.saturating_pow(attempt)))
        .min(cap)
}
