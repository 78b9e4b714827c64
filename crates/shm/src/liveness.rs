//! Process liveness by pid plus start time, so that a reused pid is not taken for the process
//! that died.
//!
//! The start time is field 22 of `/proc/<pid>/stat` (clock ticks since boot). A zombie (state
//! `Z` or `X`) counts as dead: it can hold no lease, and a killed child stays a zombie until its
//! parent reaps it.

use std::sync::OnceLock;

/// A process identity: pid and start time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProcessId {
    /// The pid.
    pub pid: u32,
    /// Start time in clock ticks since boot.
    pub start_time: u64,
}

/// What `/proc/<pid>/stat` says about a pid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ProcState {
    /// Running (or sleeping, stopped...) with this start time.
    Running(u64),
    /// No such process, or a zombie.
    Gone,
}

/// Reads state and start time of `pid`.
pub(crate) fn proc_state(pid: u32) -> ProcState {
    if pid == 0 || pid > i32::MAX as u32 {
        return ProcState::Gone;
    }
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return ProcState::Gone;
    };
    parse_stat(&stat).map_or(ProcState::Gone, |(state, start)| {
        if state == 'Z' || state == 'X' {
            ProcState::Gone
        } else {
            ProcState::Running(start)
        }
    })
}

/// Parses the state (field 3) and start time (field 22) of a `/proc/<pid>/stat` line. The
/// command name (field 2) is in parentheses and may contain spaces and parentheses, so fields
/// are counted after the last `)`.
fn parse_stat(stat: &str) -> Option<(char, u64)> {
    let rest = &stat[stat.rfind(')')? + 1..];
    let mut fields = rest.split_ascii_whitespace();
    let state = fields.next()?.chars().next()?;
    // Field 3 is `state`; field 22 is 19 fields further.
    let start = fields.nth(18)?.parse().ok()?;
    Some((state, start))
}

/// Whether the process `pid` that started at `start_time` is still alive. A `start_time` of 0
/// (an identity still being written) matches any live process with that pid.
pub(crate) fn is_alive(pid: u64, start_time: u64) -> bool {
    let Ok(pid) = u32::try_from(pid) else {
        return false;
    };
    match proc_state(pid) {
        ProcState::Running(s) => start_time == 0 || s == start_time,
        ProcState::Gone => false,
    }
}

/// This process's identity (computed once).
pub fn current() -> ProcessId {
    static ME: OnceLock<ProcessId> = OnceLock::new();
    *ME.get_or_init(|| {
        let pid = std::process::id();
        let start_time = match proc_state(pid) {
            ProcState::Running(s) => s,
            // /proc is not mounted: fall back to "any process with this pid".
            ProcState::Gone => 0,
        };
        ProcessId { pid, start_time }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_names_with_spaces_and_parens() {
        let line = "1234 (a b) c)) S 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 987654 20 21";
        assert_eq!(parse_stat(line), Some(('S', 987654)));
        assert_eq!(parse_stat("garbage"), None);
    }

    #[test]
    fn self_is_alive_and_pid_reuse_is_detected() {
        let me = current();
        assert!(me.start_time > 0);
        assert!(is_alive(me.pid.into(), me.start_time));
        assert!(!is_alive(me.pid.into(), me.start_time + 1));
        assert!(!is_alive(0, 0));
        assert!(!is_alive(u64::MAX, 0));
    }
}
