//! Typed errors, one enum per fallible operation; each names the segment it is about.

use std::io;

/// Opening (or validating) an existing segment failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SegmentOpenError {
    /// The topic name cannot name a segment.
    #[error("invalid topic name {topic:?}: {reason}")]
    InvalidTopic {
        /// The name given.
        topic: String,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// No segment of that name exists (no writer has created it yet, or it was removed).
    #[error("segment {segment} does not exist")]
    DoesNotExist {
        /// The segment path.
        segment: String,
    },
    /// The segment exists but this user may not open it (segments are mode 0600 by default).
    #[error("segment {segment}: permission denied")]
    PermissionDenied {
        /// The segment path.
        segment: String,
    },
    /// The creator has not finished initializing the segment (or died while doing so).
    #[error("segment {segment} is not initialized yet")]
    NotInitialized {
        /// The segment path.
        segment: String,
    },
    /// The segment does not start with the syncscan magic number: not a Multi-Buffer, or
    /// scribbled over.
    #[error("segment {segment}: bad magic {found:#018x} (not a syncscan Multi-Buffer, or overwritten)")]
    BadMagic {
        /// The segment path.
        segment: String,
        /// The value found.
        found: u64,
    },
    /// The segment was made by an incompatible version of syncscan-shm.
    #[error("segment {segment}: layout version {found}, this build reads version {expected}")]
    VersionMismatch {
        /// The segment path.
        segment: String,
        /// The version found.
        found: u32,
        /// The version this build reads.
        expected: u32,
    },
    /// A size or offset in the header disagrees with what it must be.
    #[error("segment {segment}: layout field {field} is {found}, expected {expected}")]
    LayoutMismatch {
        /// The segment path.
        segment: String,
        /// The field that mismatched.
        field: &'static str,
        /// The value found.
        found: u64,
        /// The value expected (for range checks: the limit).
        expected: u64,
    },
    /// The segment belongs to a uid this reader does not trust (readers open only segments
    /// owned by their own effective uid, root included, unless told to trust the owner).
    #[error(
        "segment {segment} is owned by {}, mode {mode:04o}, not by this process's uid {euid}: \
         refusing to read it (trust that owner with --trust-uid {owner_uid}, a pipeline's \
         [buffers] trust_uids, or the reader's `trust` option)",
        crate::owner::describe(*.owner_uid, .owner_name)
    )]
    UntrustedOwner {
        /// The segment path.
        segment: String,
        /// The owner's uid.
        owner_uid: u32,
        /// The owner's user name, if the password database has one.
        owner_name: Option<String>,
        /// The file's permission bits.
        mode: u32,
        /// This process's effective uid.
        euid: u32,
    },
    /// A writer may take over only a segment its own effective uid owns with exactly the mode
    /// it asks for; this one is someone else's or has other permissions.
    #[error(
        "segment {segment} is owned by {}, mode {mode:04o}; a writer of uid {euid} takes over only \
         its own segments with mode {expected_mode:04o}: refusing to take it over (remove it, \
         as its owner, or use another topic)",
        crate::owner::describe(*.owner_uid, .owner_name)
    )]
    TakeoverRefused {
        /// The segment path.
        segment: String,
        /// The owner's uid.
        owner_uid: u32,
        /// The owner's user name, if the password database has one.
        owner_name: Option<String>,
        /// The file's permission bits.
        mode: u32,
        /// The mode this writer creates segments with.
        expected_mode: u32,
        /// This process's effective uid.
        euid: u32,
    },
    /// The name in `/dev/shm` is not a regular file (a directory, fifo or device).
    #[error("segment {segment} is not a regular file")]
    NotARegularFile {
        /// The segment path.
        segment: String,
    },
    /// An operating-system call failed.
    #[error("segment {segment}: {op}: {source}")]
    Io {
        /// The segment path.
        segment: String,
        /// The call that failed.
        op: &'static str,
        /// The OS error.
        #[source]
        source: io::Error,
    },
}

/// Creating or taking over a writer failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WriterOpenError {
    /// The segment could not be created or opened.
    #[error(transparent)]
    Open(#[from] SegmentOpenError),
    /// The requested slot count or capacity is out of range.
    #[error("segment {segment}: invalid configuration: {reason}")]
    InvalidConfig {
        /// The segment path.
        segment: String,
        /// What is out of range.
        reason: String,
    },
    /// Another live process is the writer of this buffer.
    #[error("segment {segment} already has a live writer (pid {pid})")]
    WriterAlive {
        /// The segment path.
        segment: String,
        /// The writer's pid.
        pid: u64,
    },
    /// A previous writer left the segment with another layout and live readers still use it.
    #[error(
        "segment {segment} has {found_slots} slots of {found_capacity} B and live readers; \
         cannot take it over with {slots} slots of {capacity} B"
    )]
    IncompatibleTakeover {
        /// The segment path.
        segment: String,
        /// Slots in the existing segment.
        found_slots: u32,
        /// Capacity in the existing segment.
        found_capacity: u64,
        /// Slots requested.
        slots: u32,
        /// Capacity requested.
        capacity: u64,
    },
}

/// Opening a reader failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReaderOpenError {
    /// The segment could not be opened or failed validation.
    #[error(transparent)]
    Open(#[from] SegmentOpenError),
    /// A live reader already uses this name on this buffer.
    #[error("segment {segment}: reader name {name:?} is in use by live pid {pid}")]
    NameInUse {
        /// The segment path.
        segment: String,
        /// The name.
        name: String,
        /// The process that holds it.
        pid: u64,
    },
    /// The reader name is empty or too long.
    #[error("segment {segment}: invalid reader name {name:?}: must be 1 to {max} bytes")]
    InvalidName {
        /// The segment path.
        segment: String,
        /// The name given.
        name: String,
        /// The longest name, [`crate::MAX_READER_NAME`].
        max: usize,
    },
    /// Every reader entry is taken by a live reader.
    #[error("segment {segment}: all {max} reader entries are in use")]
    TooManyReaders {
        /// The segment path.
        segment: String,
        /// The number of reader entries.
        max: u32,
    },
}

/// No slot could be loaned.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LoanError {
    /// [`crate::Writer::loan_lossless`] only: every unleased slot still holds an entry a fifo
    /// reader has not taken yet. Nothing was overwritten; try again later.
    #[error("segment {segment}: a fifo reader is a whole ring behind")]
    FifoReaderBehind {
        /// The segment path.
        segment: String,
    },
    /// Every slot is leased by a reader; the writer does not wait. Readers hold too many
    /// entries for this slot count.
    #[error("segment {segment}: all {slots} slots are leased by readers")]
    AllSlotsLeased {
        /// The segment path.
        segment: String,
        /// The slot count.
        slots: u32,
    },
}

/// Publishing failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PublishError {
    /// The entry is larger than the slot capacity; nothing was published.
    #[error("segment {segment}: entry of {len} B exceeds the slot capacity of {capacity} B")]
    TooLarge {
        /// The segment path.
        segment: String,
        /// The entry's length.
        len: usize,
        /// The slot capacity.
        capacity: usize,
    },
    /// No slot was free.
    #[error(transparent)]
    Loan(#[from] LoanError),
}

/// Receiving failed (nothing was lost by the call itself).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecvError {
    /// The writer process died; every entry it published has been delivered. The reader stays
    /// attached and picks up a restarted writer.
    #[error("segment {segment}: writer (pid {pid}) died")]
    WriterDead {
        /// The segment path.
        segment: String,
        /// The dead writer's pid.
        pid: u64,
    },
    /// The writer closed the buffer; every entry it published has been delivered. A new writer
    /// may take the segment over later.
    #[error("segment {segment}: writer closed")]
    WriterClosed {
        /// The segment path.
        segment: String,
    },
    /// A field read from shared memory is out of range: the segment was scribbled over.
    #[error("segment {segment} is corrupt: {what}")]
    Corrupt {
        /// The segment path.
        segment: String,
        /// What was out of range.
        what: String,
    },
}
