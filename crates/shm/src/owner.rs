//! Who may be trusted: segment owners, the effective uid, and the uids a reader accepts.
//!
//! A segment is a file in `/dev/shm`; whoever owns it can read and write every byte of it. A
//! reader therefore opens only segments owned by its own effective uid, plus the uids it is
//! told to trust (per reader with [`TrustUids`] in the reader options, or for the whole
//! process with [`set_process_trust`]). Root is not special: a segment owned by another uid
//! is refused to root the same way. The threat model is in `ARCHITECTURE.md` (shm section).

use std::sync::Mutex;

/// Owners of a segment a reader accepts besides its own effective uid (at most
/// [`TrustUids::MAX`] uids; a small fixed array, so that reader options stay `Copy`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TrustUids {
    uids: [u32; TrustUids::MAX],
    len: u8,
}

/// More uids were given than [`TrustUids`] holds.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("at most {max} trusted uids may be given ({given} were)")]
pub struct TooManyTrustedUids {
    /// The limit, [`TrustUids::MAX`].
    pub max: usize,
    /// How many were given.
    pub given: usize,
}

impl TrustUids {
    /// Most uids a [`TrustUids`] holds.
    pub const MAX: usize = 8;

    /// Trust nobody but the effective uid (the default).
    pub const fn none() -> TrustUids {
        TrustUids {
            uids: [0; TrustUids::MAX],
            len: 0,
        }
    }

    /// Trust these uids too (duplicates are kept once).
    pub fn new(uids: &[u32]) -> Result<TrustUids, TooManyTrustedUids> {
        let mut t = TrustUids::none();
        for &u in uids {
            if t.contains(u) {
                continue;
            }
            if usize::from(t.len) == TrustUids::MAX {
                return Err(TooManyTrustedUids {
                    max: TrustUids::MAX,
                    given: uids.len(),
                });
            }
            t.uids[usize::from(t.len)] = u;
            t.len += 1;
        }
        Ok(t)
    }

    /// The trusted uids.
    pub fn as_slice(&self) -> &[u32] {
        &self.uids[..usize::from(self.len)]
    }

    /// Whether `uid` is in the list.
    pub fn contains(&self, uid: u32) -> bool {
        self.as_slice().contains(&uid)
    }
}

static PROCESS_TRUST: Mutex<TrustUids> = Mutex::new(TrustUids::none());

/// Sets the uids every reader of this process trusts in addition to its own options (what
/// `--trust-uid` and a pipeline's `[buffers] trust_uids` set). Replaces the previous list.
pub fn set_process_trust(uids: TrustUids) {
    *PROCESS_TRUST.lock().unwrap_or_else(|p| p.into_inner()) = uids;
}

/// The uids set with [`set_process_trust`].
pub fn process_trust() -> TrustUids {
    *PROCESS_TRUST.lock().unwrap_or_else(|p| p.into_inner())
}

/// Whether a reader with options `trust` accepts a segment owned by `owner`: its own
/// effective uid, a uid of `trust`, or one set with [`set_process_trust`].
pub fn trusts_owner(owner: u32, trust: &TrustUids) -> bool {
    owner == effective_uid() || trust.contains(owner) || process_trust().contains(owner)
}

/// This process's effective uid.
pub fn effective_uid() -> u32 {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() }
}

/// The user name of `uid` from the password database, if it has one.
pub fn user_name(uid: u32) -> Option<String> {
    let mut buf = vec![0u8; 1024];
    loop {
        // SAFETY: an all-zero passwd is a valid value; getpwuid_r fills it.
        let mut pw: libc::passwd = unsafe { core::mem::zeroed() };
        let mut out: *mut libc::passwd = core::ptr::null_mut();
        // SAFETY: every pointer is valid for the call: `pw` and `out` are locals, `buf` is
        // `buf.len()` writable bytes; the strings it fills point into `buf`.
        let rc = unsafe { libc::getpwuid_r(uid, &mut pw, buf.as_mut_ptr().cast(), buf.len(), &mut out) };
        if rc == libc::ERANGE && buf.len() < 1 << 20 {
            buf.resize(buf.len() * 4, 0);
            continue;
        }
        if rc != 0 || out.is_null() || pw.pw_name.is_null() {
            return None;
        }
        // SAFETY: getpwuid_r succeeded, so pw_name is a NUL-terminated string inside `buf`,
        // which is still alive.
        let name = unsafe { std::ffi::CStr::from_ptr(pw.pw_name) };
        return Some(name.to_string_lossy().into_owned());
    }
}

/// `uid 65534 (nobody)`, or `uid 1234` without a name.
pub(crate) fn describe(uid: u32, name: &Option<String>) -> String {
    match name {
        Some(n) => format!("uid {uid} ({n})"),
        None => format!("uid {uid}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trust_list_dedups_and_is_bounded() {
        let t = TrustUids::new(&[5, 5, 7]).unwrap();
        assert_eq!(t.as_slice(), &[5, 7]);
        assert!(t.contains(7) && !t.contains(6));
        let many: Vec<u32> = (0..=TrustUids::MAX as u32).collect();
        assert_eq!(
            TrustUids::new(&many),
            Err(TooManyTrustedUids {
                max: TrustUids::MAX,
                given: TrustUids::MAX + 1
            })
        );
        assert!(TrustUids::new(&many[..TrustUids::MAX]).is_ok());
    }

    #[test]
    fn own_uid_is_trusted_and_root_has_a_name() {
        assert!(trusts_owner(effective_uid(), &TrustUids::none()));
        assert!(!trusts_owner(effective_uid().wrapping_add(12345), &TrustUids::none()));
        assert_eq!(user_name(0).as_deref(), Some("root"));
    }
}
