//! Error types, one per fallible operation.

use std::path::PathBuf;

/// A configuration that cannot work, rejected when a type is built (never on the hot path).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The base rate of a pulse train must be 1 Hz ..= 1 MHz.
    #[error("base rate {rate_hz} Hz is out of range (1 Hz ..= 1 MHz)")]
    BaseRate {
        /// The rejected rate.
        rate_hz: u32,
    },
    /// A divider of 0 would never fire.
    #[error("divider of output {output} is 0")]
    ZeroDivider {
        /// The output's position.
        output: usize,
    },
    /// The divider mask has 32 bits.
    #[error("{count} divided outputs requested; at most 32 fit the divider mask")]
    TooManyOutputs {
        /// How many were requested.
        count: usize,
    },
    /// A numeric parameter is outside its meaningful range.
    #[error("{name} = {value} is out of range ({expected})")]
    OutOfRange {
        /// The parameter.
        name: &'static str,
        /// Its value, printed.
        value: String,
        /// What is accepted.
        expected: &'static str,
    },
}

/// Why a sync message could not be received or decoded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BridgeError {
    /// The frame does not have the fixed size.
    #[error("sync frame has {len} bytes, expected {expected}")]
    Length {
        /// Bytes received.
        len: usize,
        /// The frame size.
        expected: usize,
    },
    /// The frame does not start with the magic number.
    #[error("sync frame magic is {found:#010x}, expected {expected:#010x}")]
    Magic {
        /// What was found.
        found: u32,
        /// The magic number.
        expected: u32,
    },
    /// The frame's format version is not supported.
    #[error("sync frame version {found} is not supported (this build reads version {supported})")]
    Version {
        /// What was found.
        found: u8,
        /// What this build reads.
        supported: u8,
    },
    /// The CRC does not match the content.
    #[error("sync frame CRC is {found:#010x}, content gives {computed:#010x}")]
    Crc {
        /// The CRC in the frame.
        found: u32,
        /// The CRC of the content.
        computed: u32,
    },
    /// The transport failed.
    #[error("sync bridge I/O error: {0}")]
    Io(#[from] std::io::Error),
}

/// What is wrong with one line of a device log (`device_time,arrival_time`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LogLineError {
    /// The line does not have two comma-separated fields.
    #[error("expected 2 comma-separated fields `device_time,arrival_time`, found {found}")]
    FieldCount {
        /// How many fields were found.
        found: usize,
    },
    /// A field is not a number in the stated unit.
    #[error("{column} `{text}` is not a number in unit `{unit}`{hint}")]
    Number {
        /// `device_time` or `arrival_time`.
        column: &'static str,
        /// The offending text.
        text: String,
        /// The unit it was read in.
        unit: String,
        /// A hint (e.g. a fraction in a tick count).
        hint: &'static str,
    },
    /// A value does not fit 64-bit nanoseconds.
    #[error("{column} `{text}` in unit `{unit}` overflows 64-bit nanoseconds")]
    Overflow {
        /// `device_time` or `arrival_time`.
        column: &'static str,
        /// The offending text.
        text: String,
        /// The unit it was read in.
        unit: String,
    },
}

/// Why a device log could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LogError {
    /// A line is malformed.
    #[error("{}:{line}: {error}", path.display())]
    Line {
        /// The file (or `-` for standard input).
        path: PathBuf,
        /// The 1-based line number.
        line: usize,
        /// What is wrong with it.
        error: LogLineError,
    },
    /// The log has no data rows.
    #[error("{}: no `device_time,arrival_time` rows", path.display())]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// Reading failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// A unit string (`s`, `ms`, `us`, `ns`, `ticks:HZ`) that is not understood.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown time unit `{text}`: expected s, ms, us, ns or ticks:HZ (e.g. ticks:3312787)")]
pub struct UnitError {
    /// The rejected text.
    pub text: String,
}
